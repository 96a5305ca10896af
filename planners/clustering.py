"""Cluster-first step of DM1: split the customers into M groups, one per vehicle.

In the spirit of Pustilnik & Borrelli 2024 (arXiv 2403.13906): clustering turns the
fleet problem into M single-vehicle problems small enough to solve exactly.

Score. The dissimilarity of two nodes is the *time-equivalent* of travelling between
them under the planning bounds,
    d_ij = ½ (T̂_ij + T̂_ji) + ½ (Ê_ij + Ê_ji) / r,
the travel time plus the charging time that replaces the energy spent (r = charge
rate). It is what a route pays per edge, so groups that are tight in d are cheap
tours for both the time limit and the battery, and it adapts as SA1 learns.

Method. Balanced k-medoids on d: medoids seeded farthest-first (the first is the
customer farthest from the depot, or the ``restart``-th farthest for restarts), then
alternate (1) assignment in order of regret (gap between a customer's nearest and
second-nearest medoid, largest first) to the nearest medoid whose group is not full
(capacity ⌈n/M⌉, since the vehicles are identical), and (2) medoid update (the member
minimising the summed d to its group and the depot), until the groups repeat. The
clustering score minimised over restarts is Σ_groups Σ_members d(member, medoid).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from planners.problem import ProblemData


def dissimilarity(problem: ProblemData) -> np.ndarray:
    """d_ij: symmetric time-equivalent of the edge (travel time + recharge time)."""
    d = problem.time + problem.energy / problem.charge_rate
    out: np.ndarray = 0.5 * (d + d.T)
    return out


def _medoid(group: Sequence[int], d: np.ndarray, depot: int) -> int:
    """The member of ``group`` nearest the rest of it and the depot (ties: the lowest id)."""
    return min(group, key=lambda m: (sum(d[m, x] for x in group) + d[m, depot], m))


def _kmedoids(
    d: np.ndarray, depot: int, customers: list[int], k: int, restart: int
) -> tuple[list[list[int]], float]:
    n = len(customers)
    cap = math.ceil(n / k)
    order = sorted(customers, key=lambda c: (-d[depot, c], c))
    medoids = [order[restart % n]]
    while len(medoids) < k:
        far = max(
            (c for c in customers if c not in medoids),
            key=lambda c: (min(d[c, m] for m in medoids), -c),
        )
        medoids.append(far)
    seen: set[tuple[tuple[int, ...], ...]] = set()
    groups: list[list[int]] = []
    for _ in range(50):
        dist = np.array([[d[c, m] for m in medoids] for c in customers])
        srt = np.sort(dist, axis=1)
        regret = srt[:, 1] - srt[:, 0] if k > 1 else srt[:, 0]
        groups = [[] for _ in range(k)]
        for ci in sorted(range(n), key=lambda i: (-regret[i], customers[i])):
            for g in np.argsort(dist[ci], kind="stable"):
                if len(groups[g]) < cap:
                    groups[g].append(customers[ci])
                    break
        key = tuple(tuple(sorted(g)) for g in groups)
        if key in seen:
            break
        seen.add(key)
        medoids = [_medoid(g, d, depot) if g else medoids[i] for i, g in enumerate(groups)]
    score = sum(d[c, medoids[i]] for i, g in enumerate(groups) for c in g)
    return [sorted(g) for g in groups], float(score)


def cluster_customers(
    problem: ProblemData, customers: Sequence[int], n_groups: int, restarts: int = 1
) -> list[list[int]]:
    """Split ``customers`` into ``n_groups`` balanced groups (best score over restarts)."""
    if n_groups < 1:
        raise ValueError(f"n_groups: must be ≥ 1, got {n_groups}")
    cust = sorted(int(c) for c in customers)
    if n_groups == 1 or len(cust) <= 1:
        return [cust] + [[] for _ in range(n_groups - 1)]
    if len(cust) <= n_groups:
        return [[c] for c in cust] + [[] for _ in range(n_groups - len(cust))]
    d = dissimilarity(problem)
    best: tuple[float, list[list[int]]] | None = None
    for r in range(restarts):
        groups, score = _kmedoids(d, problem.depot, cust, n_groups, r)
        if best is None or score < best[0] - 1e-12:
            best = (score, groups)
    assert best is not None
    return best[1]
