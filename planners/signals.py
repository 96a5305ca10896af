"""Level 1 signal types (Sec. III of the paper): ô1, x̂1, m̂1, π1 and π̂1.

Plain frozen dataclasses: the engine passes them between the levels, so they
carry data only, no behaviour beyond trivial views.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class EdgeObservation:
    """ô1: one completed traversal of edge (from_node → to_node) by one vehicle.

    ``time`` and ``energy`` are the totals of the traversal (s, SOC %); the arrival
    fields are the vehicle's state on reaching ``to_node``.
    """

    vehicle: int
    from_node: int
    to_node: int
    time: float
    energy: float
    arrival_soc: float
    arrival_time: float


@dataclass(frozen=True)
class VehicleState:
    """x̂1,i = [P̂_i, SOĈ_i, T̂_i]: node, SOC (%) and time since the start of the day (s)."""

    vehicle: int
    node: int
    soc: float
    time: float


@dataclass(frozen=True, eq=False)
class EdgeBounds:
    """m̂1: per-edge bounds of time and energy from eq. (pe), with sample counts.

    Arrays are (n, n); entry [i, j] is the edge R_ij (equal to [j, i] when edges are
    undirected). Planning uses the upper bounds ``time_hi`` and ``energy_hi``.
    """

    time_lo: np.ndarray
    time_hi: np.ndarray
    energy_lo: np.ndarray
    energy_hi: np.ndarray
    counts: np.ndarray

    def upper(self) -> tuple[np.ndarray, np.ndarray]:
        """(T̂, Ê) upper bounds, the weights DM1 plans with."""
        return self.time_hi, self.energy_hi

    def expected(self) -> tuple[np.ndarray, np.ndarray]:
        """(T, E) expected under the uniform model of eq. (pe): the middle of [â, b̂] on
        edges with two or more samples, the upper bound where the prior still stands (with
        no data its middle would be a guess, not an expectation)."""
        learned = self.counts >= 2
        return (
            np.where(learned, 0.5 * (self.time_lo + self.time_hi), self.time_hi),
            np.where(learned, 0.5 * (self.energy_lo + self.energy_hi), self.energy_hi),
        )


@dataclass(frozen=True)
class Stop:
    """One row of π1,i (eq. planagenti): node, expected SOC and time on arrival, charge time.

    ``charge_time`` (s) is spent at the node after arriving (chargers only).
    """

    node: int
    soc_ref: float
    k_ref: float
    charge_time: float = 0.0


@dataclass(frozen=True)
class VehiclePlan:
    """π1,i: the ordered stops of one vehicle; ``stops[0]`` is where it starts."""

    vehicle: int
    stops: tuple[Stop, ...]
    served: tuple[int, ...]
    feasible: bool = True

    @property
    def nodes(self) -> tuple[int, ...]:
        return tuple(s.node for s in self.stops)

    @property
    def tour_time(self) -> float:
        """Time from the first stop to the arrival at the last (travel plus charging)."""
        return self.stops[-1].k_ref - self.stops[0].k_ref if self.stops else 0.0

    @property
    def min_soc(self) -> float:
        return min(s.soc_ref for s in self.stops)


@dataclass(frozen=True)
class FleetPlan:
    """π1 = [π1,1, …, π1,M] plus what could not be served.

    ``unservable``: customers no vehicle can reach and return from even fully charged;
    ``unserved``: the rest of the customers left out of every route.
    """

    plans: tuple[VehiclePlan, ...]
    unserved: tuple[int, ...] = ()
    unservable: tuple[int, ...] = ()
    groups: tuple[tuple[int, ...], ...] = field(default=())

    @property
    def n_served(self) -> int:
        return sum(len(p.served) for p in self.plans)

    @property
    def total_time(self) -> float:
        return sum(p.tour_time for p in self.plans)


@dataclass(frozen=True)
class PlanStatus:
    """π̂1,i: the states reached so far and the forecast of the rest of the plan.

    ``forecast`` are the predicted states x̄1(k+1|k), … at the remaining stops of the
    plan under the current model m̂1 (upper bounds), charging by the problem's rule
    (:func:`planners.charging.charge_at`: with ``plan_soc`` up to the planned departure SOC,
    so the charge times follow the actual SOC).
    """

    vehicle: int
    past: tuple[VehicleState, ...]
    forecast: tuple[VehicleState, ...]
    next_index: int
    forecast_feasible: bool
