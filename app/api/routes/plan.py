"""/plan: Level 1 alone (DM1) on a graph the caller gives → π1.

The request is checked here (caps, the graph, Level 1 settings: a 422 in milliseconds, no
planner slot taken); the plan is computed in a planner process of its own
(app/plan_worker.py), bounded in work, time and memory.
"""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Depends, Request
from pydantic import ValidationError

from app.api.deps import get_settings
from app.errors import ApiError, InvalidInput
from app.plan_compute import problem_of
from app.plan_worker import Busy, PlanFailed
from app.schemas.plan import PlanRequest, PlanResponse
from app.settings import Settings
from planners.settings import Level1Settings
from sim.config import validation_message

router = APIRouter(tags=["plan"])


@router.post(
    "/plan",
    response_model=PlanResponse,
    summary="Plan a fleet with Level 1 alone",
)
async def plan(
    body: PlanRequest, request: Request, settings: Annotated[Settings, Depends(get_settings)]
) -> PlanResponse:
    """DM1 (clustering + exact routing with charging) on the given T̂/Ê: π1 per vehicle.

    Each route search is bounded (``optimal: false`` and ``bound`` say that one stopped at
    its budget with the best route it had); a plan past the wall-clock or memory limit is a
    503, more plans at once than the server computes a 429 with ``Retry-After``."""
    customers = sum(nd.kind == "customer" for nd in body.nodes)
    if customers > settings.max_plan_customers:
        raise InvalidInput(
            f"at most {settings.max_plan_customers} customers per plan on this server "
            f"(got {customers}; the exact router grows exponentially)",
            "nodes",
        )
    if body.fleet_size > settings.max_vehicles:
        raise InvalidInput(f"at most {settings.max_vehicles} vehicles", "fleet_size")
    try:
        l1 = Level1Settings.model_validate_json(body.settings_json(), strict=True)
    except ValidationError as e:
        field, _, reason = validation_message(e).partition(": ")
        raise InvalidInput(reason, f"settings.{field}" if reason else "settings") from None
    problem_of(body)  # the graph as the planner needs it: else a 422 on the field at fault
    pool, plans = request.app.state.plan_pool, request.app.state.metrics.plans
    t0 = time.perf_counter()
    try:
        out = await pool.run(
            body.model_dump(mode="json"), l1.model_dump(mode="json"), request.is_disconnected
        )
    except ApiError as e:
        outcome = {Busy: "busy", PlanFailed: "failed"}.get(type(e), "invalid")
        plans.labels(outcome).observe(time.perf_counter() - t0)
        raise
    answer = PlanResponse.model_validate(out)
    plans.labels(answer.bound or "optimal").observe(time.perf_counter() - t0)
    return answer
