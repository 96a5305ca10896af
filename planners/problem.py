"""Immutable Level 1 problem data: the graph, its planning weights and the fleet.

PyVRP style: one frozen object holds everything the routers need; building it
validates it, so a router never meets a NaN, a missing edge or a negative weight.
Units: seconds for time, SOC percent for energy, SOC percent per second for the
charge rate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from planners.charging import CHARGING_RULES, ChargingRule


class NodeKind(StrEnum):
    """Role of a node of the task graph G(D, R)."""

    DEPOT = "depot"
    CUSTOMER = "customer"
    CHARGER = "charger"


@dataclass(frozen=True, eq=False)
class ProblemData:
    """One Level 1 routing problem (an energy-constrained VRP with charging).

    ``time[i, j]`` and ``energy[i, j]`` are the weights the planner must respect,
    i.e. the upper bounds T̂, Ê of the edge R_ij (eq. (pe)); the diagonal is ignored.
    Vehicles start at ``depot`` and must be back there within ``time_limit``
    seconds of the start of the day, with SOC ≥ ``reserve_soc`` at every node.
    ``charging`` names how a vehicle charges when its arrival SOC differs from the plan
    (:mod:`planners.charging`); the routers' plans are the same under both rules.
    """

    kinds: tuple[NodeKind, ...]
    time: np.ndarray
    energy: np.ndarray
    fleet_size: int = 2
    battery_capacity: float = 100.0
    reserve_soc: float = 0.0
    charge_rate: float = 3.0
    time_limit: float = float("inf")
    charging: ChargingRule = "plan_soc"
    customers: tuple[int, ...] = field(init=False)
    chargers: tuple[int, ...] = field(init=False)
    depot: int = field(init=False)

    def __post_init__(self) -> None:
        kinds = tuple(NodeKind(k) for k in self.kinds)
        object.__setattr__(self, "kinds", kinds)
        n = len(kinds)
        depots = [i for i, k in enumerate(kinds) if k is NodeKind.DEPOT]
        if len(depots) != 1:
            raise ValueError(f"kinds: need exactly one depot, got {len(depots)}")
        for name in ("time", "energy"):
            arr = np.array(getattr(self, name), dtype=float)
            if arr.shape != (n, n):
                raise ValueError(f"{name}: shape {arr.shape}, expected ({n}, {n}) for {n} nodes")
            off = ~np.eye(n, dtype=bool)
            bad = np.argwhere(np.isnan(arr) & off)
            if bad.size:
                i, j = bad[0]
                raise ValueError(f"{name}[{i}, {j}]: missing edge (NaN)")
            bad = np.argwhere(~np.isfinite(arr) & off)
            if bad.size:
                i, j = bad[0]
                raise ValueError(f"{name}[{i}, {j}]: must be finite, got {arr[i, j]}")
            bad = np.argwhere((arr < 0) & off)
            if bad.size:
                i, j = bad[0]
                raise ValueError(f"{name}[{i}, {j}]: must be ≥ 0, got {arr[i, j]}")
            np.fill_diagonal(arr, 0.0)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if int(self.fleet_size) != self.fleet_size or self.fleet_size < 1:
            raise ValueError(f"fleet_size: must be a positive integer, got {self.fleet_size}")
        if not (np.isfinite(self.battery_capacity) and self.battery_capacity > 0):
            raise ValueError(f"battery_capacity: must be > 0, got {self.battery_capacity}")
        if not (0 <= self.reserve_soc < self.battery_capacity):
            raise ValueError(
                f"reserve_soc: must be in [0, battery_capacity), got {self.reserve_soc}"
            )
        if not (np.isfinite(self.charge_rate) and self.charge_rate > 0):
            raise ValueError(f"charge_rate: must be > 0, got {self.charge_rate}")
        if np.isnan(self.time_limit) or self.time_limit <= 0:
            raise ValueError(f"time_limit: must be > 0, got {self.time_limit}")
        if self.charging not in CHARGING_RULES:
            raise ValueError(f"charging: must be one of {CHARGING_RULES}, got {self.charging!r}")
        object.__setattr__(self, "depot", depots[0])
        object.__setattr__(
            self, "customers", tuple(i for i, k in enumerate(kinds) if k is NodeKind.CUSTOMER)
        )
        object.__setattr__(
            self, "chargers", tuple(i for i, k in enumerate(kinds) if k is NodeKind.CHARGER)
        )

    @property
    def n_nodes(self) -> int:
        return len(self.kinds)

    @property
    def usable_energy(self) -> float:
        """Energy between a full battery and the reserve: the longest stretch between charges."""
        return self.battery_capacity - self.reserve_soc

    def with_weights(self, time: np.ndarray, energy: np.ndarray) -> ProblemData:
        """The same problem planned with other edge weights (e.g. newly learned bounds)."""
        return ProblemData(
            kinds=self.kinds,
            time=time,
            energy=energy,
            fleet_size=self.fleet_size,
            battery_capacity=self.battery_capacity,
            reserve_soc=self.reserve_soc,
            charge_rate=self.charge_rate,
            time_limit=self.time_limit,
            charging=self.charging,
        )

    @classmethod
    def from_edges(
        cls,
        kinds: Sequence[NodeKind | str],
        edges: Mapping[tuple[int, int], tuple[float, float]],
        *,
        directed: bool = False,
        **fleet: float,
    ) -> ProblemData:
        """Build from ``{(i, j): (time, energy)}``; undirected edges give both directions.

        Every ordered pair of distinct nodes needs a weight; a missing one is an error
        naming the pair (the task graph of the paper is complete).
        """
        n = len(kinds)
        time = np.full((n, n), np.nan)
        energy = np.full((n, n), np.nan)
        for (i, j), (t, e) in edges.items():
            if not (0 <= i < n and 0 <= j < n) or i == j:
                raise ValueError(f"edges: ({i}, {j}) is not an edge between two of {n} nodes")
            time[i, j], energy[i, j] = t, e
            if not directed:
                time[j, i], energy[j, i] = t, e
        for i in range(n):
            for j in range(n):
                if i != j and np.isnan(time[i, j]) and (i, j) not in edges:
                    raise ValueError(f"edges: missing edge ({i}, {j})")
        return cls(kinds=tuple(kinds), time=time, energy=energy, **fleet)  # type: ignore[arg-type]
