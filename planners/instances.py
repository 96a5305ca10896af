"""Random paper-like instances (Sec. V): uniform nodes on a square grid, complete graph.

Used by the tests and the benchmark of Level 1; the engine builds its own worlds.
An edge's energy is α × length with α ∈ [0.2, 0.5] and its time length / speed with
V_max ∈ [3, 10] m/s, as in the paper. ``bounds='prior'`` plans with conservative
weights (slowest speed, largest α, both with a margin), ``bounds='tight'`` with the
edge's own worst case (its α_max, its V_max), i.e. what eq. (pe) converges to.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from planners.problem import NodeKind, ProblemData


def random_instance(
    seed: int,
    n_customers: int = 20,
    n_chargers: int = 2,
    fleet_size: int = 2,
    grid: float = 100.0,
    time_limit: float = 120.0,
    reserve_soc: float = 5.0,
    bounds: Literal["prior", "tight"] = "prior",
    prior_margin: float = 1.2,
) -> tuple[ProblemData, np.ndarray]:
    """Return (problem, positions) for a seeded random world."""
    rng = np.random.default_rng(seed)
    n = 1 + n_customers + n_chargers
    pos = rng.uniform(0.0, grid, size=(n, 2))
    length = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    a = rng.uniform(0.2, 0.5, size=(n, n))
    b = rng.uniform(0.2, 0.5, size=(n, n))
    alpha_max = np.triu(np.maximum(a, b), 1)
    alpha_max = alpha_max + alpha_max.T
    v = np.triu(rng.uniform(3.0, 10.0, size=(n, n)), 1)
    v = v + v.T + np.eye(n)
    if bounds == "prior":
        time = prior_margin * length / 3.0
        energy = prior_margin * 0.5 * length
    else:
        time = length / v
        energy = alpha_max * length
    kinds = [NodeKind.DEPOT] + [NodeKind.CUSTOMER] * n_customers + [NodeKind.CHARGER] * n_chargers
    problem = ProblemData(
        kinds=tuple(kinds),
        time=time,
        energy=energy,
        fleet_size=fleet_size,
        reserve_soc=reserve_soc,
        time_limit=time_limit,
    )
    return problem, pos


def small_instance(seed: int) -> ProblemData:
    """Seeded small instance for heuristic-vs-MILP comparisons (tests and benchmark).

    4–8 customers, 1–2 vehicles, 1–2 chargers; time limit, reserve and bounds vary with
    the seed so that time binds on some instances and energy on others.
    """
    rng = np.random.default_rng(1000 + seed)
    problem, _ = random_instance(
        seed,
        n_customers=int(rng.integers(4, 9)),
        n_chargers=int(rng.integers(1, 3)),
        fleet_size=int(rng.integers(1, 3)),
        time_limit=float(rng.choice([45.0, 60.0, 80.0])),
        reserve_soc=float(rng.choice([5.0, 30.0, 50.0])),
        bounds="prior" if seed % 2 else "tight",
    )
    return problem


def skewed_instance(seed: int) -> ProblemData:
    """Seeded small instance whose weights break the triangle inequality, for DM1 vs MILP.

    Each direction of each edge has its own speed V_max ∈ [1, 10] m/s and α ∈ [0.1, 0.6]
    (asymmetric), so a detour through other nodes is often faster or cheaper than the
    direct edge; sizes, time limit and reserve vary with the seed as in
    :func:`small_instance`, with a 100 % battery that several customers can exhaust.
    """
    rng = np.random.default_rng(5000 + seed)
    n_customers = int(rng.integers(4, 9))
    n_chargers = int(rng.integers(1, 3))
    n = 1 + n_customers + n_chargers
    pos = rng.uniform(0.0, 100.0, size=(n, 2))
    length = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
    speed = rng.uniform(1.0, 10.0, size=(n, n))
    alpha = rng.uniform(0.1, 0.6, size=(n, n))
    kinds = [NodeKind.DEPOT] + [NodeKind.CUSTOMER] * n_customers + [NodeKind.CHARGER] * n_chargers
    return ProblemData(
        kinds=tuple(kinds),
        time=length / speed,
        energy=alpha * length,
        fleet_size=int(rng.integers(1, 3)),
        reserve_soc=float(rng.choice([5.0, 30.0])),
        time_limit=float(rng.choice([45.0, 60.0, 80.0])),
    )
