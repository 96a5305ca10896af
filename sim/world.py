"""The example world of Sec. V: nodes on a grid, per-edge energy rates and speed limits.

A :class:`World` is immutable problem data, generated once per run from a
:class:`WorldConfig` and a seed. It holds what the *plant* knows (the true
α ranges and V_max of every edge, eq. alpha) and what the *planner* may know
(node positions and the conservative prior bounds of time and energy). The
day's true α_ij is drawn by :meth:`World.alpha_for_day`, deterministic in the
seed and the day, so two runs on the same world see the same days.

With ``resample_unreachable`` the layout is conditioned on every customer being reachable
under the priors (docs/world.md, *Worlds with every customer reachable*); by default it is
the paper's uniform draw.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Self

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from planners.charging import ChargingRule
from planners.problem import NodeKind, ProblemData
from planners.reach import unservable_customers
from sim.config_file import read_config_file
from sim.layout import Layout

PositiveFloat = Annotated[float, Field(gt=0)]
MIN_GRID_SIZE = 10.0  # [m]: see WorldConfig.grid_size
RESAMPLE_ATTEMPTS = 1000  # paper preset, seeds 0-49: at most 222 draws needed (docs/world.md)


class WorldConfig(BaseModel):
    """Parameters of the generated world. Every field can be overridden.

    Defaults are the ``paper`` preset: the values the paper gives (Sec. V) and
    our calibrated choices where it is silent (``docs/world.md``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    n_customers: int = Field(20, ge=1, le=200, description="Customer nodes D1..DL.")
    n_chargers: int = Field(2, ge=0, le=20, description="Charging stations.")
    n_vehicles: int = Field(2, ge=1, le=20, description="Fleet size M.")
    grid_size: float = Field(
        225.0,
        ge=MIN_GRID_SIZE,
        description=f"Side of the square [0, grid_size]^2 on which nodes are uniform [m]; at "
        f"least {MIN_GRID_SIZE:g} m (50 times Level 0's arrival tolerance of 0.2 m, the "
        "braking distance from 10 m/s): on smaller grids many nodes lie within the tolerance "
        "of each other (reached without a control step, such an edge teaches nothing).",
    )
    depot_at_center: bool = Field(
        False, description="Place the depot at the grid centre instead of uniformly at random."
    )
    alpha_min: float = Field(0.2, gt=0, description="Global lower limit of α_min,ij (eq. alpha).")
    alpha_max: float = Field(0.5, gt=0, description="Global upper limit of α_max,ij (eq. alpha).")
    v_min: PositiveFloat = Field(3.0, description="Lower limit of V_max,ij [m/s].")
    v_max: PositiveFloat = Field(10.0, description="Upper limit of V_max,ij [m/s].")
    battery: PositiveFloat = Field(
        100.0,
        le=100.0,
        description="Full state of charge: the usable capacity in SOC units. SOC is in "
        "[0, 100] in this plant (Level 0's SOC_ref too), so at most 100.",
    )
    charge_rate: PositiveFloat = Field(3.0, description="Constant charging rate [SOC/s].")
    reserve: float = Field(0.0, ge=0, description="SOC the plan keeps at every node.")
    charging: ChargingRule = Field(
        "plan_soc",
        description="At a charger: 'plan_soc' charges up to the SOC the plan departs with "
        "(less after a surplus, longer after a deficit); 'plan_time' charges for the planned "
        "time whatever the arrival SOC (planners.charging).",
    )
    time_limit: PositiveFloat = Field(160.0, description="Daily time limit for every tour [s].")
    energy_prior_factor: float = Field(
        1.0,
        ge=1.0,
        description="Prior upper energy bound b_max,E = alpha_max × (factor × distance + "
        "energy_prior_extra): the worst rate over the straight line ...",
    )
    energy_prior_extra: float = Field(
        6.0,
        ge=0,
        description="... plus this path allowance [m]: Level 0 turns partly while already "
        "moving, so its path is longer than the straight line by up to ~5 m (measured).",
    )
    time_prior_speed: PositiveFloat | None = Field(
        None,
        description=(
            "Prior upper time bound assumes this cruise speed [m/s]; None: the edge's own "
            "speed limit V_max,ij (a posted limit the planner knows) ..."
        ),
    )
    time_prior_extra: float = Field(
        4.0, ge=0, description="... plus this many seconds for accelerating, braking, turning."
    )
    resample_unreachable: bool = Field(
        False,
        description="Condition the world on every customer being reachable under the priors: "
        "while some customer is unservable on the prior-weighted Level 1 problem (a fully "
        "charged vehicle cannot reach it and be back at the depot by time_limit, chargers "
        "allowed: planners.reach.unservable_customers), redraw the whole world (positions, "
        "α ranges, speed limits) from the stream [seed, 0, k], k = 1, 2, ... Draw 0 is the "
        "default world, so seeds that need no redraw give the same world. False (default): "
        "the paper's uniform draw, whatever it leaves out of reach. Conditions the "
        "population; see docs/world.md.",
    )
    resample_attempts: int = Field(
        RESAMPLE_ATTEMPTS,
        ge=1,
        le=100_000,
        description="With resample_unreachable: at most this many draws (draw 0 included); a "
        "seed that needs more is an error. Ignored otherwise.",
    )

    layout: Layout | None = Field(
        None,
        description="Explicit nodes (and optional per-edge α ranges and speed limits) instead "
        "of the uniform draw: a world file (sim.worlds, docs/world.md). n_customers and "
        "n_chargers must then match it; depot_at_center is not used, and the readers set "
        "grid_size to the layout's extent (Layout.extent) for displays of the grid.",
    )

    @model_validator(mode="after")
    def _check_ranges(self) -> Self:
        if self.alpha_min >= self.alpha_max:
            raise ValueError(
                f"alpha_min ({self.alpha_min}) must be below alpha_max ({self.alpha_max})"
            )
        if self.v_min >= self.v_max:
            raise ValueError(f"v_min ({self.v_min}) must be below v_max ({self.v_max})")
        if self.reserve >= self.battery:
            raise ValueError(f"reserve ({self.reserve}) must be below battery ({self.battery})")
        if self.layout is not None:
            self._check_layout(self.layout)
        return self

    def _check_layout(self, layout: Layout) -> None:
        for kind, field, n in (
            ("customer", "n_customers", self.n_customers),
            ("charger", "n_chargers", self.n_chargers),
        ):
            if layout.count(kind) != n:
                raise ValueError(f"{field} ({n}) must match the layout's {layout.count(kind)}")
        if self.resample_unreachable:
            raise ValueError("resample_unreachable redraws positions: not with a layout")
        # the priors (prior_bounds) and SA0 assume every edge within the world's ranges
        for k, e in enumerate(layout.edges):
            if e.alpha_min is not None and not (
                self.alpha_min <= e.alpha_min and e.alpha_max <= self.alpha_max  # type: ignore[operator]
            ):
                raise ValueError(
                    f"layout.edges.{k}: alpha range [{e.alpha_min}, {e.alpha_max}] must lie "
                    f"within the world's [{self.alpha_min}, {self.alpha_max}]"
                )
            if e.v_max is not None and not self.v_min <= e.v_max <= self.v_max:
                raise ValueError(
                    f"layout.edges.{k}: v_max {e.v_max} must lie within the world's "
                    f"[{self.v_min}, {self.v_max}]"
                )

    @classmethod
    def from_file(cls, path: str | Path) -> WorldConfig:
        """Load overrides from a JSON or TOML file (:func:`read_config_file`; unknown keys
        are an error)."""
        return cls.model_validate(read_config_file(path))


@dataclass(frozen=True)
class World:
    """Immutable world data: node layout, true edge parameters, prior bounds.

    Matrices are symmetric (R_ij = R_ji in the plant) and indexed by node id:
    0 is the depot, 1..L customers, then the chargers.
    """

    config: WorldConfig
    seed: int
    positions: np.ndarray  # (n, 2) [m]
    kinds: tuple[NodeKind, ...]
    alpha_lo: np.ndarray  # (n, n) α_min,ij
    alpha_hi: np.ndarray  # (n, n) α_max,ij
    v_limit: np.ndarray  # (n, n) V_max,ij [m/s]
    draw: int = 0  # layout draw used: > 0 when resample_unreachable redrew it

    @property
    def n_nodes(self) -> int:
        return len(self.kinds)

    @property
    def distances(self) -> np.ndarray:
        """Straight-line distance between every pair of nodes [m]."""
        diff = self.positions[:, None, :] - self.positions[None, :, :]
        d: np.ndarray = np.hypot(diff[..., 0], diff[..., 1])
        return d

    def nodes_of(self, kind: NodeKind) -> list[int]:
        return [i for i, k in enumerate(self.kinds) if k is kind]

    def alpha_for_day(self, day: int) -> np.ndarray:
        """True α_ij of ``day`` (eq. alpha), symmetric, deterministic in (seed, day)."""
        if day < 1:
            raise ValueError(f"days are numbered from 1, got {day}")
        rng = np.random.default_rng([self.seed, 1, day])
        u = np.triu(rng.uniform(size=(self.n_nodes, self.n_nodes)), 1)
        u = u + u.T
        alpha: np.ndarray = self.alpha_lo + u * (self.alpha_hi - self.alpha_lo)
        return alpha

    def prior_bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Conservative priors (a_min, b_max) of eq. (pe) for time and energy per edge.

        Returns ``(t_lo, t_hi, e_lo, e_hi)``. The lower priors are 0 (a time or
        energy is never negative); the upper ones follow the config's factors.
        """
        d = self.distances
        cfg = self.config
        off_diag = 1.0 - np.eye(self.n_nodes)
        speed = self.v_limit if cfg.time_prior_speed is None else cfg.time_prior_speed
        t_hi = (d / speed + cfg.time_prior_extra) * off_diag
        e_hi = cfg.alpha_max * (d * cfg.energy_prior_factor + cfg.energy_prior_extra) * off_diag
        zeros = np.zeros_like(d)
        return zeros, t_hi, zeros.copy(), e_hi


def planning_problem(world: World) -> ProblemData:
    """The Level 1 problem of the world, weighted with the priors (DM1 re-weights it)."""
    cfg = world.config
    _, t_hi, _, e_hi = world.prior_bounds()
    return ProblemData(
        kinds=world.kinds,
        time=t_hi,
        energy=e_hi,
        fleet_size=cfg.n_vehicles,
        battery_capacity=cfg.battery,
        reserve_soc=cfg.reserve,
        charge_rate=cfg.charge_rate,
        time_limit=cfg.time_limit,
        charging=cfg.charging,
    )


def unreachable_customers(world: World) -> tuple[int, ...]:
    """Customers a full vehicle cannot reach and bring back by the limit under the priors.

    DM1 never plans them, so their edges are never driven and never learned: they stay out
    of reach for the whole run. Cheap (the single-customer router, no engine run).
    """
    return unservable_customers(planning_problem(world))


def generate_world(config: WorldConfig, seed: int) -> World:
    """Draw node positions, α ranges and speed limits for a run (Sec. V).

    With ``config.resample_unreachable`` redraw until every customer is reachable under
    the priors (draw 0 is the unconditioned world); ``World.draw`` says which draw it is.
    """
    world = _draw_world(config, seed, 0)
    while config.resample_unreachable and unreachable_customers(world):
        if world.draw + 1 == config.resample_attempts:
            raise ValueError(
                f"world.resample_unreachable: no layout with every customer reachable under "
                f"the priors in {config.resample_attempts} draws for seed {seed}; raise "
                f"world.resample_attempts, or make reach easier (a smaller grid_size, more "
                f"chargers, a larger battery or time_limit)"
            )
        world = _draw_world(config, seed, world.draw + 1)
    return world


def _draw_world(config: WorldConfig, seed: int, draw: int) -> World:
    """One draw of the layout: draw 0 from the stream [seed, 0], draw k from [seed, 0, k].

    With an explicit ``config.layout`` the positions are the layout's (none drawn) and the
    edge parameters are drawn from the same stream in the same order, then the layout's
    per-edge values replace the drawn ones.
    """
    rng = np.random.default_rng([seed, 0] if draw == 0 else [seed, 0, draw])
    n = 1 + config.n_customers + config.n_chargers
    if config.layout is None:
        positions = rng.uniform(0.0, config.grid_size, size=(n, 2))
        if config.depot_at_center:
            positions[0] = config.grid_size / 2
    else:
        positions = np.array([[p.x, p.y] for p in config.layout.ordered()], dtype=float)
    kinds = (
        (NodeKind.DEPOT,)
        + (NodeKind.CUSTOMER,) * config.n_customers
        + (NodeKind.CHARGER,) * config.n_chargers
    )
    # α_min,ij < α_max,ij, both within [alpha_min, alpha_max]: two sorted uniforms.
    pair = np.sort(rng.uniform(config.alpha_min, config.alpha_max, size=(2, n, n)), axis=0)
    alpha_lo, alpha_hi = (_symmetric(m) for m in pair)
    v_limit = _symmetric(rng.uniform(config.v_min, config.v_max, size=(n, n)))
    if config.layout is not None:
        _apply_edges(config.layout, alpha_lo, alpha_hi, v_limit)
    for m in (alpha_lo, alpha_hi, v_limit):
        m.setflags(write=False)
    positions.setflags(write=False)
    return World(config, seed, positions, kinds, alpha_lo, alpha_hi, v_limit, draw)


def _apply_edges(
    layout: Layout, alpha_lo: np.ndarray, alpha_hi: np.ndarray, v_limit: np.ndarray
) -> None:
    """The layout's per-edge α ranges and speed limits, both directions (R_ij = R_ji)."""
    index = layout.index()
    for e in layout.edges:
        i, j = index[str(e.i)], index[str(e.j)]
        if e.alpha_min is not None:
            alpha_lo[i, j] = alpha_lo[j, i] = e.alpha_min
            alpha_hi[i, j] = alpha_hi[j, i] = e.alpha_max
        if e.v_max is not None:
            v_limit[i, j] = v_limit[j, i] = e.v_max


def _symmetric(m: np.ndarray) -> np.ndarray:
    """Mirror the upper triangle so that R_ij and R_ji share their parameters."""
    upper = np.triu(m, 1)
    out: np.ndarray = upper + upper.T + np.diag(np.diag(m))
    return out
