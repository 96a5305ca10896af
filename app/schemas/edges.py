"""Wire schemas of edges: observations (ô1) and bounds by day (eq. pe)."""

from __future__ import annotations

from pydantic import BaseModel

from app.schemas.records import FROM_ROWS, from_records
from sim.results import EdgeDayBounds


class ObservationOut(BaseModel):  # ô1: the store's row (EdgeObservationRow), not a record's
    model_config = FROM_ROWS

    day: int
    vehicle: int
    from_node: int
    to_node: int
    time: float
    energy: float
    inherited: bool
    source_run_id: int | None


@from_records(EdgeDayBounds)
class BoundsOut(BaseModel):
    model_config = FROM_ROWS


class EdgeSummary(BaseModel):
    i: int
    j: int
    observations: int
    latest: BoundsOut | None


class EdgeDetail(BaseModel):
    i: int
    j: int
    observations: list[ObservationOut]
    bounds: list[BoundsOut]
