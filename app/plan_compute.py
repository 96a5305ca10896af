"""The computation of POST /plan (DM1 on the caller's graph), as plain data in and out: it runs
in a planner process of its own (app/plan_worker.py), under the router's work budget.

:func:`problem_of` is also the request handler's check of the graph (app/api/routes/plan.py),
so a malformed graph is a 422 before any planner process is used."""

from __future__ import annotations

import time
from typing import Any

from app.errors import InvalidInput
from app.schemas.plan import PlannedVehicle, PlanRequest, PlanResponse
from planners.dm1 import DecisionMaker1
from planners.problem import ProblemData
from planners.routing import work_budget
from planners.settings import Level1Settings

Pair = tuple[int, int]


def _check_graph(body: PlanRequest) -> None:
    """What the planner assumes of the graph, each fault a 422 on its dotted field: one depot,
    the reserve below the battery, every edge between two of the nodes and given once, an
    edge for every pair. Linear in nodes and edges, so a body of many nodes and few edges
    costs no n × n matrix (ProblemData's, built once the graph is complete)."""
    n = len(body.nodes)
    depots = [k for k, nd in enumerate(body.nodes) if nd.kind == "depot"]
    if not depots:
        raise InvalidInput('no depot: one node must be of kind "depot"', "nodes")
    if len(depots) > 1:
        raise InvalidInput(
            f"a second depot (the first is nodes.{depots[0]}); a plan has one",
            f"nodes.{depots[1]}.kind",
        )
    if body.reserve >= body.battery:
        raise InvalidInput(f"must be below the battery ({body.battery:g})", "reserve")
    first: dict[Pair, int] = {}
    for k, e in enumerate(body.edges):
        for end, v in (("i", e.i), ("j", e.j)):
            if v >= n:
                raise InvalidInput(f"no node {v}: the nodes are 0 to {n - 1}", f"edges.{k}.{end}")
        if e.i == e.j:
            raise InvalidInput(f"an edge joins two nodes, not node {e.i} to itself", f"edges.{k}.j")
        key = (e.i, e.j) if body.directed else (min(e.i, e.j), max(e.i, e.j))
        if first.setdefault(key, k) != k:
            raise InvalidInput(
                f"edge {key} is given twice (first as edges.{first[key]})", f"edges.{k}"
            )
    if len(first) < (n * (n - 1) if body.directed else n * (n - 1) // 2):
        # name the first missing pair, row by row: the first node with fewer than n − 1
        # edges (out-edges if directed), then its first neighbour without one
        degree = [0] * n
        for i, j in first:
            degree[i] += 1
            if not body.directed:
                degree[j] += 1
        i = next(v for v in range(n) if degree[v] < n - 1)
        j = next(
            w for w in range(n)
            if w != i and ((i, w) if body.directed or i < w else (w, i)) not in first
        )  # fmt: skip
        need = (
            "every ordered pair of nodes needs one (directed)"
            if body.directed
            else ("every pair of nodes needs one")
        )
        raise InvalidInput(f"missing edge ({i}, {j}): {need}", "edges")


def problem_of(body: PlanRequest) -> ProblemData:
    """The Level 1 problem of a request, or a 422 on the field at fault (see _check_graph)."""
    _check_graph(body)
    edges = {
        ((e.i, e.j) if body.directed else (min(e.i, e.j), max(e.i, e.j))): e.weights()
        for e in body.edges
    }
    try:
        return ProblemData.from_edges(
            [nd.kind for nd in body.nodes],
            edges,
            directed=body.directed,
            fleet_size=body.fleet_size,
            battery_capacity=body.battery,
            reserve_soc=body.reserve,
            charge_rate=body.charge_rate,
            time_limit=body.time_limit,
        )
    except ValueError as e:
        msg = str(e)
        field, _, reason = msg.partition(": ")
        names = {"kinds": "nodes", "battery_capacity": "battery", "reserve_soc": "reserve"}
        raise InvalidInput(reason or msg, names.get(field, field) if reason else None) from None


def compute(
    body: dict[str, Any],
    level1: dict[str, Any],
    labels: int,
    seconds: float,
    since: float | None = None,
) -> dict[str, Any]:
    """The plan of the (validated) request ``body``, as the JSON of a PlanResponse, within
    ``labels`` per route search and ``seconds`` from ``since`` (a ``time.monotonic()``,
    which is one clock for every process of the machine; default: now)."""
    req = PlanRequest.model_validate(body)
    problem = problem_of(req)
    t0 = time.perf_counter()
    if since is not None:
        seconds = since + seconds - time.monotonic()
    with work_budget(labels=labels, seconds=seconds) as budget:
        fleet = DecisionMaker1(Level1Settings(**level1)).plan(problem)
    dt = time.perf_counter() - t0
    return PlanResponse(
        plans=[PlannedVehicle.model_validate(p) for p in fleet.plans],
        unserved=list(fleet.unserved),
        unservable=list(fleet.unservable),
        n_served=fleet.n_served,
        total_time=fleet.total_time,
        solve_s=dt,
        optimal=budget.reached is None,
        bound=budget.reached,
    ).model_dump(mode="json")
