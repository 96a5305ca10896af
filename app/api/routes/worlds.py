"""/worlds: upload a world file or instance (201 + Location), list, get."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query, Response
from sqlalchemy.orm import Session

from app import worlds as ops
from app.api.deps import PathInt, get_db, get_settings
from app.db.models import DB_INT_MAX
from app.schemas.worlds import WorldDetail, WorldPage, WorldUpload
from app.settings import Settings

router = APIRouter(prefix="/worlds", tags=["worlds"])

Db = Annotated[Session, Depends(get_db)]
Cfg = Annotated[Settings, Depends(get_settings)]


@router.post("", status_code=201, response_model=WorldDetail, summary="Store a world")
def create_world(body: WorldUpload, response: Response, db: Db, settings: Cfg) -> WorldDetail:
    """Validate a world file (TOML/JSON), a CEC-12 .evrp or an E-VRPTW instance and store
    it; the same world again gets the same id. Launch runs on it with POST /runs
    ``{"world_id": id}``."""
    row = ops.store_world(db, body, settings)
    db.commit()
    response.headers["Location"] = f"/api/v1/worlds/{row.id}"
    return ops.world_detail(row)


@router.get("", response_model=WorldPage, summary="List stored worlds, newest first")
def list_worlds(
    db: Db,
    settings: Cfg,
    uploaded: Annotated[
        bool | None,
        Query(description="true: uploaded worlds only; false: generated ones; unset: all."),
    ] = None,
    limit: Annotated[int, Query(ge=1, le=DB_INT_MAX)] = 50,
    offset: Annotated[int, Query(ge=0, le=DB_INT_MAX)] = 0,
) -> WorldPage:
    limit = min(limit, settings.page_size_max)
    rows, total = ops.list_worlds(db, uploaded, limit, offset)
    items = [ops.world_summary(r) for r in rows]
    return WorldPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{world_id}", response_model=WorldDetail, summary="A stored world")
def get_world(world_id: PathInt, db: Db) -> WorldDetail:
    return ops.world_detail(ops.get_world_row(db, world_id))
