"""Wire schema of a vehicle-day trace (documentation of the JSON the trace route writes)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from app.schemas.days import StopOut
from app.schemas.records import FROM_ROWS


class Pi1(BaseModel):
    model_config = FROM_ROWS

    seq: int = Field(..., description="0: the day-start plan; then each re-plan.")
    time: float
    cause: str
    stops: list[StopOut]


class Pi0(BaseModel):
    """π0 of one traversal at departure (eq. batch): time since the day start and SOC."""

    from_node: int
    to_node: int
    t: list[float]
    soc: list[float | None]


class Planned(BaseModel):
    pi1: list[Pi1]
    pi0: list[Pi0]


class TraceOut(BaseModel):
    run_id: int
    day: int
    vehicle: int
    n_steps: int = Field(..., description="Rows of the full trace (one per control step).")
    every: int | None = Field(
        ...,
        description="Kept every n-th row (and the last); null with max_points, whose rows "
        "are evenly spaced, not a stride.",
    )
    executed: dict[str, list[float | int | None]] = Field(
        ..., description="Column per field: t, z, y, theta, v, soc, a, delta, edge_from, ..."
    )
    planned: Planned
    traversals: list[dict[str, Any]] = Field(
        ...,
        description="Per traversal: every field of results.json's traversals (sim.results."
        "Traversal: nodes, α true/estimated, planned and executed T and E, restarts, ...) but "
        "its π0 (plan_t, plan_soc), which is in planned.pi0.",
    )
