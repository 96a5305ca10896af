"""Which customers some route can serve at all: DM1's unservable set (a certificate).

A customer is *unservable* when no walk of a fully charged vehicle from the depot through
it and back (any nodes in between, chargers any number of times, any charge up to full)
keeps SOC ≥ reserve at every node and is back by the time limit. Times and energies per
edge need not obey the triangle inequality (speeds and α are per edge), so a customer
whose direct round trip does not fit may still be served by a route through other nodes:
only this search over walks, not the single-customer route, may declare it unservable.

Walks relax the router's routes (a route visits a customer once), so a customer found
servable here may still go unserved in the plan; one declared unservable can never be
served by any plan (sound, and exact on instances whose walks are routes).

Search per customer c: best-first label setting over (node, c visited yet), with the
router's charging model and dominance (planners.routing: a label is travel time t, energy
so far E, headroom h before the next charger; the tour time is t + max(0, E − B0)/r) and
admissible lower bounds (shortest-path time and energy) for pruning. A successful walk
certifies every customer it passes, so one search often settles several.
"""

from __future__ import annotations

import heapq

import numpy as np

from planners.labels import EPS
from planners.problem import NodeKind, ProblemData
from planners.routing import _shortest, route_group

# A heap entry of the walk search: (lower bound of the walk's time, tie, t, E, h, node,
# phase, parent entry)
_Entry = tuple[float, int, float, float, float, int, int, "_Entry | None"]


def unservable_customers(problem: ProblemData) -> tuple[int, ...]:
    """Customers that no walk of a fully charged vehicle serves and brings back by the limit
    (see the module doc).

    Two quick tests settle most customers before the search: the exact route of the customer
    alone (served: servable), and necessary conditions on shortest paths (not met:
    unservable); only the customers left between them are searched.
    """
    st, se = _shortest(problem.time), _shortest(problem.energy)
    may = set(_may_be_served(problem, st, se))
    servable = {c for c in may if route_group(problem, [c]).served}
    weights = (problem.time.tolist(), problem.energy.tolist())  # once, not per search
    for c in sorted(may - servable):
        if c not in servable:
            servable.update(_walk_through(problem, c, st, se, weights))
    return tuple(c for c in problem.customers if c not in servable)


def _may_be_served(problem: ProblemData, st: np.ndarray, se: np.ndarray) -> list[int]:
    """Customers that pass the necessary conditions of a walk through them: the fastest way
    there and back fits the time limit (charging only adds time), and some refill point x
    reachable from the depot and some y that reaches the depot (the depot or a charger, each
    hop between refills within a full battery) have se(x, c) + se(c, y) within a full battery
    (the stretch of the walk from its last refill before c to its first after)."""
    full, depot = problem.usable_energy + EPS, problem.depot

    def closure(step: np.ndarray) -> list[int]:  # hubs reached from the depot by hops ≤ full
        seen, todo = {depot}, [depot]
        while todo:
            x = todo.pop()
            for y in problem.chargers:
                if y not in seen and step[x, y] <= full:
                    seen.add(y)
                    todo.append(y)
        return sorted(seen)

    out_hubs, back_hubs = closure(se), closure(se.T)  # reachable; reaching the depot
    return [
        c
        for c in problem.customers
        if st[depot, c] + st[c, depot] <= problem.time_limit + EPS
        and se[out_hubs, c].min() + se[c, back_hubs].min() <= full
    ]


def _walk_through(
    problem: ProblemData,
    target: int,
    st: np.ndarray,
    se: np.ndarray,
    weights: tuple[list[list[float]], list[list[float]]],
) -> tuple[int, ...]:
    """The customers on a feasible walk depot → ``target`` → depot, or () if none
    (``weights``: the time and energy matrices as nested lists)."""
    n, depot = problem.n_nodes, problem.depot
    tw, ew = weights
    is_ch = [k is NodeKind.CHARGER for k in problem.kinds]
    inv_r, full = 1.0 / problem.charge_rate, problem.usable_energy
    b0, avail = full, problem.time_limit + EPS  # a full battery at the start

    def f(e: float) -> float:  # charging time the route's energy needs (routing's model)
        return (e - b0) * inv_r if e > b0 else 0.0

    # Lower bounds on what is left: to the target then home (phase 0), or home (phase 1).
    rest_t = [st[:, target] + st[target, depot], st[:, depot]]
    rest_e = [se[:, target] + se[target, depot], se[:, depot]]
    to_ch = se[:, [*problem.chargers, depot]].min(axis=1)
    need_h = [np.minimum(to_ch, se[:, target]), to_ch]  # headroom to reach the next refill
    # Non-dominated labels per (phase, node): (t + f(E), t + E/r, E, h).
    kept: list[list[list[tuple[float, float, float, float]]]] = [
        [[] for _ in range(n)] for _ in range(2)
    ]
    # Heap entries: (lower bound of the walk's time, tie, t, E, h, node, phase, parent entry).
    start: _Entry = (0.0, 0, 0.0, 0.0, b0, depot, 0, None)
    heap = [start]
    tie = 1
    while heap:
        entry = heapq.heappop(heap)
        _, _, t, e, h, v, phase, _ = entry
        if phase == 1 and v == depot:
            path: list[int] = []
            x: _Entry | None = entry
            while x is not None:
                path.append(x[5])
                x = x[7]
            return tuple({u for u in path if problem.kinds[u] is NodeKind.CUSTOMER})
        for w in range(n):
            if w == v:
                continue
            de = ew[v][w]
            h2 = h - de
            if h2 < -EPS:
                continue
            ph = 1 if phase == 1 or w == target else 0
            if is_ch[w]:
                h2 = full
            elif h2 < need_h[ph][w] - EPS:
                continue
            t2, e2 = t + tw[v][w], e + de
            if t2 + rest_t[ph][w] + f(e2 + rest_e[ph][w]) > avail:
                continue
            ft, te = t2 + f(e2), t2 + e2 * inv_r
            bucket = kept[ph][w]
            if any(
                oh >= h2 - EPS and ((oft <= ft + EPS) if oe <= e2 else (ote <= te + EPS))
                for oft, ote, oe, oh in bucket
            ):
                continue
            bucket[:] = [
                o
                for o in bucket
                if not (h2 >= o[3] and ((ft <= o[0]) if e2 <= o[2] else (te <= o[1])))
            ]
            bucket.append((ft, te, e2, h2))
            # best first by a lower bound of the whole walk's time: a way through is found early
            key = ft + rest_t[ph][w]
            heapq.heappush(heap, (key, tie, t2, e2, h2, w, ph, entry))
            tie += 1
    return ()
