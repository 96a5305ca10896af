"""/runs/{id}/edges and /edges/{i}/{j}: edge observations (ô1) and bounds by day (eq. pe)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app import runs as ops
from app.api.deps import PathInt, get_db
from app.db.models import EdgeBoundRow, EdgeObservationRow
from app.errors import NotFound
from app.schemas.edges import BoundsOut, EdgeDetail, EdgeSummary, ObservationOut
from planners.sa1 import edge_key
from sim.config import RunConfig

router = APIRouter(prefix="/runs", tags=["edges"])
Db = Annotated[Session, Depends(get_db)]


@router.get("/{run_id}/edges", response_model=list[EdgeSummary], summary="Learned edges")
def list_edges(run_id: PathInt, db: Db) -> list[EdgeSummary]:
    """Every edge with history: its number of observations and its latest bounds."""
    ops.get_run(db, run_id)
    counts = dict(
        ((i, j), n)
        for i, j, n in db.execute(
            select(EdgeObservationRow.i, EdgeObservationRow.j, func.count())
            .where(EdgeObservationRow.run_id == run_id)
            .group_by(EdgeObservationRow.i, EdgeObservationRow.j)
        )
    )
    # Only each edge's latest row: a long run stores one per edge and day
    last_day = (
        select(EdgeBoundRow.i, EdgeBoundRow.j, func.max(EdgeBoundRow.day).label("day"))
        .where(EdgeBoundRow.run_id == run_id)
        .group_by(EdgeBoundRow.i, EdgeBoundRow.j)
        .subquery()
    )
    latest = {
        (b.i, b.j): b
        for b in db.scalars(
            select(EdgeBoundRow).join(
                last_day,
                (EdgeBoundRow.run_id == run_id)
                & (EdgeBoundRow.i == last_day.c.i)
                & (EdgeBoundRow.j == last_day.c.j)
                & (EdgeBoundRow.day == last_day.c.day),
            )
        )
    }
    keys = sorted(set(counts) | set(latest))
    return [
        EdgeSummary(
            i=i,
            j=j,
            observations=counts.get((i, j), 0),
            latest=BoundsOut.model_validate(latest[(i, j)]) if (i, j) in latest else None,
        )
        for i, j in keys
    ]


@router.get("/{run_id}/edges/{i}/{j}", response_model=EdgeDetail, summary="One edge's learning")
def get_edge(run_id: PathInt, i: PathInt, j: PathInt, db: Db) -> EdgeDetail:
    """Observations (T, E) with day and vehicle, and the bounds at the end of every day.

    Edges are undirected (R_ij = R_ji) unless the run's ``level1.directed``: then (i, j) and
    (j, i) are two edges, else they name the same one. A bounds row
    of day ``first_day − 1`` is the model the run started from (inherited history).
    """
    run = ops.get_run(db, run_id)
    n = run.world.n_nodes
    if not (0 <= i < n and 0 <= j < n) or i == j:
        raise NotFound(f"({i}, {j}) is not an edge of the run's {n}-node world")
    i, j = edge_key(i, j, RunConfig.model_validate(run.config).level1_settings().directed)
    obs = db.scalars(
        select(EdgeObservationRow)
        .where(
            EdgeObservationRow.run_id == run_id,
            EdgeObservationRow.i == i,
            EdgeObservationRow.j == j,
        )
        .order_by(EdgeObservationRow.id)
    )
    bounds = db.scalars(
        select(EdgeBoundRow)
        .where(EdgeBoundRow.run_id == run_id, EdgeBoundRow.i == i, EdgeBoundRow.j == j)
        .order_by(EdgeBoundRow.day)
    )
    return EdgeDetail(
        i=i,
        j=j,
        observations=[ObservationOut.model_validate(o) for o in obs],
        bounds=[BoundsOut.model_validate(b) for b in bounds],
    )
