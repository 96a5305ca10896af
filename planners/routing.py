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

Sharing. The labels of a served set S (after its moves to chargers) depend on the start
and on S only, not on the rest of the group: they come from labels of subsets of S, and
where those subsets stand in their layers' visiting order (which fixes the order of the
buckets and of the insertions into them, so which of two equal labels is kept) is settled
within the same sub-lattice, given the order in which S's customers are tried. So the
search runs set by set: a set's buckets are filled from its predecessors in the order the
layer-by-layer search visits them (_Served.key), the very insertions it makes. DM1's
groups are sorted, so the calls of one plan (same problem, same start) share every common
subset: re-solving a group with a customer more or less builds only the sets holding it.
A call still counts all the labels of its search in ``Route.work``, shared or not, and
returns exactly the route of the search without sharing.

Budget. The search is exponential in the group's size. Inside :func:`work_budget` a call
stops after the set at which its labels (counted as ``Route.work`` counts them, shared or
not, so the cut does not depend on what earlier calls left in the lattice) exceed the
budget's ``labels``, or the budget's deadline has passed; it goes on as a beam (from the
sets it reached, the BEAM_WIDTH of least tour time so far per layer, built from the beam
alone) and returns the best route of both (``Route.exact`` False); the budget records which
bound it reached.
Without a budget, or within it, the search and its route are unchanged.
"""

from __future__ import annotations

import gc
import itertools
import threading
import time
import weakref
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np

from planners import native
from planners.labels import EPS, Label
from planners.problem import NodeKind, ProblemData

# the label loops, compiled where a build can be had (planners/native.py)
_ops = native.load("planners.labels")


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
    # False: the search stopped at its work budget (best route of the sets it reached)
    exact: bool = field(default=True, compare=False)


@dataclass
class WorkBudget:
    """Bounds on each search of :func:`route_group` run inside :func:`work_budget`."""

    labels: int | None = None  # labels one search may count (as Route.work counts them)
    deadline: float | None = None  # time.monotonic() after which every search stops
    reached: str | None = None  # the first bound a search stopped at: "labels" or "seconds"

    def exceeded(self, work: int) -> bool:
        """Whether a search with ``work`` labels so far must stop (and record why)."""
        why = None
        if self.labels is not None and work > self.labels:
            why = "labels"
        elif self.deadline is not None and time.monotonic() > self.deadline:
            why = "seconds"
        if why is not None and self.reached is None:
            self.reached = why
        return why is not None


_BUDGET: ContextVar[WorkBudget | None] = ContextVar("routing_budget", default=None)


def out_of_time() -> bool:
    """Whether the deadline of the :func:`work_budget` in force has passed (recorded as its
    bound, as a search would); False outside one. For the work around the searches that a
    plan may leave undone, e.g. DM1's improvement, whose re-solves past the deadline would
    each still run a search to its first set and a beam."""
    budget = _BUDGET.get()
    return budget is not None and budget.deadline is not None and budget.exceeded(0)


@contextmanager
def work_budget(labels: int | None = None, seconds: float | None = None) -> Iterator[WorkBudget]:
    """Bound every :func:`route_group` search in this context (thread, task) by ``labels``
    per search and a common deadline ``seconds`` from now; yields the budget, whose
    ``reached`` tells whether any search stopped short."""
    deadline = None if seconds is None else time.monotonic() + seconds
    budget = WorkBudget(labels, deadline)
    token = _BUDGET.set(budget)
    try:
        yield budget
    finally:
        _BUDGET.reset(token)


@dataclass(frozen=True)
class _Graph:
    """Per-problem lookup tables (nested lists: faster than numpy scalars in the search)."""

    time: list[list[float]]
    energy: list[list[float]]
    time_to: list[list[float]]  # transposed: time_to[w][v] = time[v][w]
    energy_to: list[list[float]]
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
            time_to=problem.time.T.tolist(),
            energy_to=problem.energy.T.tolist(),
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


@dataclass(eq=False)
class _Served:
    """The labels of one served set S after its moves to chargers, in visiting order
    (bucket by bucket), with what the search needs of them.

    A label is [t, E, h, node, parent label, alive, t + f(E), t + E/r]; the last two are
    the keys of the dominance test, cached because the test runs ~10^5 times per group;
    ``alive`` is cleared when a later label in the bucket dominates it.
    """

    labels: list[Label]
    # Where S stands in its layer's visiting order. The layer-by-layer search creates S at
    # its first candidate: (the key of the set it came from, the index there of the label
    # it came from, the rank of the customer added) orders the creations lexicographically.
    key: tuple[int, ...]
    home: list[Label]  # the labels that can close the tour at the depot, in order,
    home_time: list[float]  # with their tour times


_Lattice = dict[int, _Served | None]

# The lattices of the last few (problem, start node, start SOC, start time): served set (bit
# mask over node ids) → its labels, or None if no label reaches it. Shared by the calls on
# sorted groups, whose customer order (by id) agrees on every subset. DM1 uses one problem
# and start per plan; older lattices would only burden memory and the garbage collector.
# A set is published complete and never changed after, so concurrent calls may share.
_LATTICES: list[tuple[weakref.ref[ProblemData], tuple[int, float, float], _Lattice]] = []
_LATTICES_KEPT = 2
_LATTICE_MAX_SETS = 20_000  # ~10x a plan's; a problem planned again and again starts afresh
_MISSING: Any = object()  # a set not built yet (None: built, unreachable)
BEAM_WIDTH = 16  # sets per layer of the search past its work budget (see route_group)


_LATTICES_LOCK = threading.Lock()  # the service may plan from several threads at once


def _lattice(problem: ProblemData, start: tuple[int, float, float]) -> _Lattice:
    with _LATTICES_LOCK:
        _LATTICES[:] = [x for x in _LATTICES if x[0]() is not None]
        for k, (ref, st, found) in enumerate(_LATTICES):
            if ref() is problem and st == start:
                del _LATTICES[k]
                if len(found) > _LATTICE_MAX_SETS:
                    break
                _LATTICES.insert(0, (ref, st, found))
                return found
        sets: _Lattice = {}
        _LATTICES.insert(0, (weakref.ref(problem), start, sets))
        del _LATTICES[_LATTICES_KEPT:]
        return sets


_GC_LOCK = threading.Lock()
_GC_HELD = [0, False]  # searches running, whether the collector was on before the first


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off while any search runs (threads included).

    A search allocates ~10^5 labels (lists) and keeps the lattice's labels alive, and the
    collector's passes walk them: over DM1's replayed calls (bench/profile_routing.py) the
    router with the pause was 1.59× the one before it and 1.39× the same loops interpreted
    with the pause, so ~1.14× is the pause's (one replay with the collector off throughout
    gave more, a later one less: the machine's noise is of that size). Labels form no
    reference cycles (a label points only at its parent), so reference counting
    frees them all the same; the collector is back on when the last search ends."""
    with _GC_LOCK:
        if _GC_HELD[0] == 0:
            _GC_HELD[1] = gc.isenabled()
            gc.disable()
        _GC_HELD[0] += 1
    try:
        yield
    finally:
        with _GC_LOCK:
            _GC_HELD[0] -= 1
            if _GC_HELD[0] == 0 and _GC_HELD[1]:
                gc.enable()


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
    with _collector_paused():
        return _search(problem, customers, start_node, start_soc, start_time, charge_policy)


def _search(
    problem: ProblemData,
    customers: Sequence[int],
    start_node: int | None,
    start_soc: float | None,
    start_time: float,
    charge_policy: Literal["lazy", "eager"],
) -> Route:
    g = _graph(problem)
    tw, ew = g.time, g.energy
    time_to, energy_to = g.time_to, g.energy_to
    lbt, lbe, lbr = g.lb_time_home, g.lb_energy_home, g.lb_energy_recharge
    depot = problem.depot
    s = depot if start_node is None else int(start_node)
    soc0 = problem.battery_capacity if start_soc is None else float(start_soc)
    inv_r = 1.0 / problem.charge_rate
    full = problem.usable_energy
    b0 = soc0 - problem.reserve_soc
    avail = problem.time_limit - start_time + EPS
    chargers = list(problem.chargers)
    cust = [int(c) for c in customers if int(c) != s]
    for c in cust:
        if problem.kinds[c] is not NodeKind.CUSTOMER:
            raise ValueError(f"customers: node {c} is a {problem.kinds[c]}, not a customer")
    if len(set(cust)) != len(cust):
        raise ValueError("customers: duplicates")
    n = len(cust)
    s_is_ch = problem.kinds[s] is NodeKind.CHARGER
    # Customers are tried in the group's order: by id in a sorted group, the same order as
    # in any other sorted group, so the served sets can be shared (module doc).
    sets: _Lattice
    if all(a < b for a, b in itertools.pairwise(cust)):
        sets = _lattice(problem, (s, soc0, float(start_time)))
        rank = {c: c for c in cust}
    else:
        sets = {}
        rank = {c: i for i, c in enumerate(cust)}
    bits = [(1 << c, c) for c in cust]
    # Moves to chargers, with the lower bounds of the target folded in.
    to_ch = {
        v: tuple((c, tw[v][c], ew[v][c], lbt[c], lbe[c]) for c in chargers if c != v)
        for v in [s, *cust, *chargers]
    }
    home_t, home_e = time_to[depot], energy_to[depot]  # 0 from the depot (diagonal)

    def served(labels: list[Label], key: tuple[int, ...]) -> _Served:
        home, home_time = _ops.homes(labels, home_t, home_e, b0, inv_r, avail)
        return _Served(labels, key, home, home_time)

    def build(mask: int, layer: set[int], of: _Lattice | None = None) -> _Served | None:
        """Served set ``mask`` from its predecessors (the sets one customer smaller, all
        in ``layer``, looked up in ``of`` first, then in the lattice), or None if none of
        their labels reaches it."""
        srcs = []
        for b, w in bits:
            if mask & b and (mask ^ b) in layer:
                # a set in ``layer`` was reached, so it is not None
                src = cast(_Served, (of or {}).get(mask ^ b) or sets[mask ^ b])
                first, bucket = _ops.extend(
                    src.labels, w, lbr[w] - EPS, lbt[w], lbe[w], time_to[w], energy_to[w],
                    b0, inv_r, avail,
                )  # fmt: skip
                if bucket:
                    srcs.append((src.key, first, rank[w], w, bucket))
        if not srcs:
            return None
        # Each predecessor fills its one bucket here when the search visits it: buckets
        # in the predecessors' visiting order, and the first of them creates the set.
        srcs.sort(key=lambda x: x[0])
        key = (*srcs[0][0], srcs[0][1], srcs[0][2])
        buckets = {w: bucket for _, _, _, w, bucket in srcs}
        _ops.close(buckets, to_ch, b0, inv_r, avail, full)
        return served([lab for labs in buckets.values() for lab in labs], key)

    # Layer by layer in |S|: each set's labels are taken from the lattice or built.
    h0 = full if s_is_ch else b0
    layers: list[list[int]] = []
    if h0 >= -EPS:
        if 0 not in sets:
            f0 = -b0 * inv_r if b0 < 0.0 else 0.0  # f(0)
            buckets = {s: [[0.0, 0.0, h0, s, None, True, f0, 0.0]]}
            _ops.close(buckets, to_ch, b0, inv_r, avail, full)
            sets[0] = served([lab for labs in buckets.values() for lab in labs], ())
        layers.append([0])
    work = 0
    budget = _BUDGET.get()
    cut = False
    while layers:
        layer = layers[-1]
        if not cut:  # a cut layer's labels were counted set by set
            work += sum(len(cast(_Served, sets[m]).labels) for m in layer)
        if len(layers) > n or cut:
            break
        here = set(layer)
        nxt = []
        ahead = work  # labels counted so far, with the sets of this layer reached yet
        for m in dict.fromkeys([m | b for m in layer for b, _ in bits if not m & b]):
            entry = sets.get(m, _MISSING)
            if entry is _MISSING:
                entry = sets[m] = build(m, here)
            if entry is not None:
                nxt.append(m)
                if budget is not None:
                    ahead += len(entry.labels)
                    if budget.exceeded(ahead):
                        cut, work = True, ahead
                        break
        if not nxt:
            break
        layers.append(nxt)
    # Past the budget: a beam, layer by layer from the sets reached, of the BEAM_WIDTH sets
    # with the least tour time so far; built from the beam alone (not complete, so kept out
    # of the shared lattice), they only add candidates for the best route below.
    beam: _Lattice = {}
    if cut:

        def slack(m: int) -> tuple[float, int]:
            x = beam.get(m) or sets[m]
            return min(lab[6] for lab in x.labels), m  # type: ignore[union-attr]

        front = sorted(layers[-1], key=slack)[:BEAM_WIDTH]
        while len(layers) <= n:
            here, nxt = set(front), []
            for m in dict.fromkeys([m | b for m in front for b, _ in bits if not m & b]):
                entry = sets.get(m, _MISSING)
                if entry is _MISSING:
                    entry = build(m, here, beam)
                    if entry is not None:
                        beam[m] = entry
                if entry is not None:
                    nxt.append(m)
                    work += len(entry.labels)
            if not nxt:
                break
            front = sorted(nxt, key=slack)[:BEAM_WIDTH]
            layers.append(front)
    # Best: the deepest layer that can close the tour; in it, the first best label in
    # visiting order (a later one must beat it by more than EPS).
    best: Label | None = None
    for layer in reversed(layers):
        closing = sorted(
            (x for x in (beam.get(m) or sets[m] for m in layer) if x is not None and x.home),
            key=lambda x: x.key,
        )
        if closing:
            best_time = 0.0
            for x in closing:
                for lab, cost in zip(x.home, x.home_time, strict=True):
                    if best is None or cost < best_time - EPS:
                        best, best_time = lab, cost
            break
    if best is None:
        nodes = (s,) if s == depot else (s, depot)
        return Route(nodes, (0.0,) * len(nodes), (), float("inf"), False, work, not cut)
    path: list[int] = []
    step: Label | None = best
    while step is not None:
        path.append(step[3])
        step = step[4]
    path.reverse()
    if path[-1] != depot:
        path.append(depot)
    charge = distribute_charge(problem, path, soc0, charge_policy)
    travel = sum(problem.time[a, b] for a, b in itertools.pairwise(path))
    done = tuple(v for v in path if problem.kinds[v] is NodeKind.CUSTOMER and v != s)
    return Route(tuple(path), charge, done, float(travel + sum(charge)), True, work, not cut)
