"""Exact single-vehicle router over one group of customers (DM1's per-group search).

Problem: from a start (node, SOC, time), visit a subset of the group's customers and
return to the depot, charging at chargers (any number of visits, any amount up to
full), with SOC ≥ reserve at every node and back by the time limit; lexicographically
maximise the customers served, then minimise the tour time (travel + charging).

Charging model. With a constant rate r, a route whose stretches between charging
opportunities each fit in the battery (first stretch ≤ SOC0 − reserve, later ones
≤ capacity − reserve) needs, and can be given, exactly
    Q = max(0, E_route − (SOC0 − reserve))
of charge in total (charge "just enough" at each charger; energy balance shows no
feasible schedule charges less), i.e. charging time Q / r. So a partial route is
summarised by (travel time t, energy so far E, headroom h left before the next
charger), and its tour time is t + max(0, E − B0)/r with B0 = SOC0 − reserve.

Search. Label setting over states (set S of served customers, current node), layer by
layer in |S|, with moves to a charger closed within a layer. A label L1 dominates L2
at the same state when h1 ≥ h2 and, for every completion adding (Δt, ΔE ≥ 0), L1's
final tour time is ≤ L2's: with f(E) = max(0, E − B0)/r convex, this is exactly
    E1 ≤ E2 and t1 + f(E1) ≤ t2 + f(E2), or  E1 > E2 and t1 + E1/r ≤ t2 + E2/r.
Since the time limit constrains the same quantity, every completion feasible for L2
is feasible for L1 and no worse, so discarding L2 loses no optimum. Pruning uses
admissible lower bounds only (shortest-path time and energy to the depot, shortest
energy to a charger or the depot). Hence the search is exact: it returns an optimum
of the model above (see docs/level1.md).
"""

from __future__ import annotations

import itertools
import weakref
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from planners.problem import NodeKind, ProblemData

EPS = 1e-9


@dataclass(frozen=True)
class Route:
    """A route from the start to the depot with the charge time spent at each node."""

    nodes: tuple[int, ...]
    charge_times: tuple[float, ...]
    served: tuple[int, ...]
    tour_time: float
    feasible: bool
    # labels the exact search expanded: its deterministic work, what DM1's budget counts
    work: int = field(default=0, compare=False)


@dataclass(frozen=True)
class _Graph:
    """Per-problem lookup tables (nested lists: faster than numpy scalars in the search)."""

    time: list[list[float]]
    energy: list[list[float]]
    lb_time_home: list[float]
    lb_energy_home: list[float]
    lb_energy_recharge: list[float]


_GRAPHS: weakref.WeakKeyDictionary[ProblemData, _Graph] = weakref.WeakKeyDictionary()


def _shortest(w: np.ndarray) -> np.ndarray:
    """All-pairs shortest paths (Floyd–Warshall, vectorised over one pivot at a time)."""
    d = w.copy()
    for k in range(d.shape[0]):
        d = np.minimum(d, d[:, k : k + 1] + d[k : k + 1, :])
    return d


def _graph(problem: ProblemData) -> _Graph:
    g = _GRAPHS.get(problem)
    if g is None:
        st, se = _shortest(problem.time), _shortest(problem.energy)
        home = problem.depot
        targets = [*problem.chargers, home]
        g = _Graph(
            time=problem.time.tolist(),
            energy=problem.energy.tolist(),
            lb_time_home=st[:, home].tolist(),
            lb_energy_home=se[:, home].tolist(),
            lb_energy_recharge=se[:, targets].min(axis=1).tolist(),
        )
        _GRAPHS[problem] = g
    return g


def distribute_charge(
    problem: ProblemData,
    nodes: Sequence[int],
    start_soc: float,
    policy: Literal["lazy", "eager"] = "lazy",
) -> tuple[float, ...]:
    """Charge time at each node of ``nodes`` that gives the minimal total charge Q.

    'lazy': at a charger, charge just enough to reach the next charger (or the end) at
    the reserve; 'eager': charge as much of the rest of the route as fits, up to full.
    """
    e = problem.energy
    cap, res, rate = problem.battery_capacity, problem.reserve_soc, problem.charge_rate
    legs = [float(e[a, b]) for a, b in itertools.pairwise(nodes)]
    is_ch = [problem.kinds[v] is NodeKind.CHARGER for v in nodes]
    soc = float(start_soc)
    out = []
    for k in range(len(nodes)):
        if k > 0:
            soc -= legs[k - 1]
        charge = 0.0
        if is_ch[k] and k < len(nodes) - 1:
            if policy == "lazy":
                j = k + 1
                need = legs[k]
                while j < len(nodes) - 1 and not is_ch[j]:
                    need += legs[j]
                    j += 1
            else:
                need = sum(legs[k:])
            charge = min(max(0.0, res + need - soc), cap - soc)
            charge = max(charge, 0.0)
        soc += charge
        out.append(charge / rate)
    return tuple(out)


def route_group(
    problem: ProblemData,
    customers: Sequence[int],
    start_node: int | None = None,
    start_soc: float | None = None,
    start_time: float = 0.0,
    charge_policy: Literal["lazy", "eager"] = "lazy",
) -> Route:
    """Exact best route over ``customers`` (max served, then min tour time); see module doc.

    If no route at all gets back to the depot feasibly (e.g. a vehicle re-planned with
    too little charge), returns the direct way home with ``feasible=False``.
    """
    g = _graph(problem)
    tw, ew = g.time, g.energy
    lbt, lbe, lbr = g.lb_time_home, g.lb_energy_home, g.lb_energy_recharge
    depot = problem.depot
    s = depot if start_node is None else int(start_node)
    soc0 = problem.battery_capacity if start_soc is None else float(start_soc)
    rate = problem.charge_rate
    inv_r = 1.0 / rate
    full = problem.usable_energy
    b0 = soc0 - problem.reserve_soc
    avail = problem.time_limit - start_time + EPS
    chargers = [c for c in problem.chargers]
    cust = [int(c) for c in customers if int(c) != s]
    for c in cust:
        if problem.kinds[c] is not NodeKind.CUSTOMER:
            raise ValueError(f"customers: node {c} is a {problem.kinds[c]}, not a customer")
    if len(set(cust)) != len(cust):
        raise ValueError("customers: duplicates")
    bits = [(1 << i, c) for i, c in enumerate(cust)]
    s_is_ch = problem.kinds[s] is NodeKind.CHARGER

    def f(e: float) -> float:
        return (e - b0) * inv_r if e > b0 else 0.0

    # A label is [t, E, h, node, parent, alive, t + f(E), t + E/r]; the last two are the
    # keys of the dominance test, cached because the test runs ~10^5 times per group.
    def insert(bucket: list[list], t: float, e: float, h: float, node: int, par: list) -> bool:
        ft = t + ((e - b0) * inv_r if e > b0 else 0.0)
        te = t + e * inv_r
        for o in bucket:
            if o[2] >= h and ((o[6] <= ft) if o[1] <= e else (o[7] <= te)):
                return False
        new = [t, e, h, node, par, True, ft, te]
        dead = False
        for o in bucket:
            if h >= o[2] and ((ft <= o[6]) if e <= o[1] else (te <= o[7])):
                o[5] = False
                dead = True
        if dead:
            bucket[:] = [o for o in bucket if o[5]]
        bucket.append(new)
        return True

    # Moves out of each node, with the lower bounds of the target folded in.
    to_cust = {
        v: [(bit, w, tw[v][w], ew[v][w], lbr[w] - EPS, lbt[w], lbe[w]) for bit, w in bits]
        for v in [s, *cust, *chargers]
    }
    to_ch = {
        v: [(c, tw[v][c], ew[v][c], lbt[c], lbe[c]) for c in chargers if c != v]
        for v in [s, *cust, *chargers]
    }
    h0 = full if s_is_ch else b0
    layers: list[dict[int, dict[int, list[list]]]] = [dict() for _ in range(len(cust) + 1)]
    best: tuple[int, float, list] | None = None
    work = 0
    if h0 >= -EPS:
        layers[0][0] = {s: [[0.0, 0.0, h0, s, None, True, f(0.0), 0.0]]}
    for p, layer in enumerate(layers):
        nxt = layers[p + 1] if p + 1 < len(layers) else None
        for mask, buckets in layer.items():
            # Close the layer under moves to chargers (they do not change the served set).
            queue = deque(lab for labs in buckets.values() for lab in labs)
            while queue:
                lab = queue.popleft()
                if not lab[5]:
                    continue
                t, e, h = lab[0], lab[1], lab[2]
                for c, dt, de, lt, le in to_ch[lab[3]]:
                    if de > h + EPS:
                        continue
                    t2, e2 = t + dt, e + de
                    if t2 + lt + f(e2 + le) > avail:
                        continue
                    bucket = buckets.get(c)
                    if bucket is None:
                        bucket = buckets[c] = []
                    if insert(bucket, t2, e2, full, c, lab):
                        queue.append(bucket[-1])
            for v, labs in buckets.items():
                work += len(labs)
                home_t = tw[v][depot] if v != depot else 0.0
                home_e = ew[v][depot] if v != depot else 0.0
                moves = [m for m in to_cust[v] if not mask & m[0]]
                for lab in labs:
                    t, e, h = lab[0], lab[1], lab[2]
                    # Close the tour at the depot.
                    if home_e <= h + EPS:
                        cost = t + home_t + f(e + home_e)
                        if cost <= avail and (
                            best is None or p > best[0] or (p == best[0] and cost < best[1] - EPS)
                        ):
                            best = (p, cost, lab)
                    if nxt is None:
                        continue
                    for bit, w, dt, de, lr, lt, le in moves:
                        h2 = h - de
                        if h2 < lr:
                            continue
                        t2, e2 = t + dt, e + de
                        if t2 + lt + f(e2 + le) > avail:
                            continue
                        nb = nxt.get(mask | bit)
                        if nb is None:
                            nb = nxt[mask | bit] = {}
                        bucket = nb.get(w)
                        if bucket is None:
                            bucket = nb[w] = []
                        insert(bucket, t2, e2, h2, w, lab)
    if best is None:
        nodes = (s,) if s == depot else (s, depot)
        return Route(nodes, (0.0,) * len(nodes), (), float("inf"), False, work)
    path: list[int] = []
    lab: list | None = best[2]
    while lab is not None:
        path.append(lab[3])
        lab = lab[4]
    path.reverse()
    if path[-1] != depot:
        path.append(depot)
    charge = distribute_charge(problem, path, soc0, charge_policy)
    travel = sum(problem.time[a, b] for a, b in itertools.pairwise(path))
    served = tuple(v for v in path if problem.kinds[v] is NodeKind.CUSTOMER and v != s)
    return Route(tuple(path), charge, served, float(travel + sum(charge)), True, work)


def unservable_customers(problem: ProblemData) -> tuple[int, ...]:
    """Customers that a fully charged vehicle cannot reach and bring back by the limit."""
    return tuple(c for c in problem.customers if not route_group(problem, [c]).served)
