"""The computation of POST /plan (DM1 on the caller's graph), as plain data in and out: it runs
in a planner process of its own (app/plan_worker.py), under the router's work budget."""

from __future__ import annotations

import time
from typing import Any

from app.errors import InvalidInput
from app.schemas.plan import PlannedVehicle, PlanRequest, PlanResponse
from planners.dm1 import DecisionMaker1
from planners.problem import ProblemData
from planners.routing import work_budget
from planners.settings import Level1Settings


def problem_of(body: PlanRequest) -> ProblemData:
    n = len(body.nodes)
    edges: dict[tuple[int, int], tuple[float, float]] = {}
    for k, e in enumerate(body.edges):
        if e.i >= n or e.j >= n or e.i == e.j:
            raise InvalidInput(
                f"({e.i}, {e.j}) is not a pair of two of the {n} nodes", f"edges.{k}"
            )
        key = (e.i, e.j) if body.directed else (min(e.i, e.j), max(e.i, e.j))
        if key in edges:
            raise InvalidInput(f"edge {key} is given twice", f"edges.{k}")
        edges[key] = e.weights()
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
    body: dict[str, Any], level1: dict[str, Any], labels: int, seconds: float
) -> dict[str, Any]:
    """The plan of the (validated) request ``body``, as the JSON of a PlanResponse."""
    req = PlanRequest.model_validate(body)
    problem = problem_of(req)
    t0 = time.perf_counter()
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
