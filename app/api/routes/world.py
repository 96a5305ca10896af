"""/runs/{id}/world: nodes with positions and kinds, the edges' true parameters."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from sqlalchemy.orm import Session

from app import runs as ops
from app.api.deps import PathInt, get_db
from app.schemas.world import EdgeTruth, NodeOut, WorldOut
from sim.world import WorldConfig, generate_world

router = APIRouter(prefix="/runs", tags=["world"])


@router.get("/{run_id}/world", response_model=WorldOut, summary="The run's world")
def get_world(run_id: PathInt, db: Annotated[Session, Depends(get_db)]) -> WorldOut:
    """Nodes, and per edge the plant's α range and speed limit (regenerated from the seed)."""
    run = ops.get_run(db, run_id)
    row = run.world  # an uploaded world has no seed of its own: its edges take the run's
    w = generate_world(WorldConfig.model_validate(row.config), run.seed)
    d = w.distances
    n = w.n_nodes
    edges = [
        EdgeTruth(
            i=i,
            j=j,
            distance=float(d[i, j]),
            alpha_min=float(w.alpha_lo[i, j]),
            alpha_max=float(w.alpha_hi[i, j]),
            v_max=float(w.v_limit[i, j]),
        )
        for i in range(n)
        for j in range(i + 1, n)
    ]
    nodes = [
        NodeOut(id=k, kind=w.kinds[k].value, x=float(p[0]), y=float(p[1]))
        for k, p in enumerate(w.positions)
    ]
    return WorldOut(id=row.id, seed=run.seed, config=row.config, nodes=nodes, edges=edges)
