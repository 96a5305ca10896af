"""Stored worlds: upload (validate, import, store once), list, get.

An uploaded world is a ``worlds`` row with ``seed`` NULL and its WorldConfig (with the
layout) as ``config``; a run on it (POST /runs with ``world_id``) refers to the row like a
run on a generated world refers to its own (app/runs.py). The same world uploaded twice is
stored once: its key is the sha256 of its config, whatever the name or format.
"""

from __future__ import annotations

import hashlib
import json

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.db.models import WorldRow
from app.errors import InvalidInput, NotFound
from app.schemas.world import NodeOut
from app.schemas.worlds import WorldDetail, WorldSummary, WorldUpload
from app.settings import Settings
from sim.world import WorldConfig, generate_world
from sim.worlds import WorldFileError, WorldSource, parse_world

UPLOAD_NAME = "upload"  # the source name errors give: "line 12: nodes.3.x: ..."


def upload_key(config: WorldConfig) -> str:
    blob = json.dumps({"uploaded": config.model_dump(mode="json")}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def parse_upload(body: WorldUpload, settings: Settings) -> WorldSource:
    """The world of the upload; a bad file is a 422 on ``text`` naming the line and field."""
    try:
        source = parse_world(body.text, body.format, UPLOAD_NAME)
    except WorldFileError as e:
        where = f"line {e.line}: " if e.line is not None else ""
        raise InvalidInput(where + (f"{e.field}: " if e.field else "") + e.reason, "text") from None
    cfg = source.config
    if cfg.n_customers > settings.max_customers:
        raise InvalidInput(
            f"{cfg.n_customers} customers; at most {settings.max_customers} on this server", "text"
        )
    if cfg.n_vehicles > settings.max_vehicles:
        raise InvalidInput(
            f"{cfg.n_vehicles} vehicles; at most {settings.max_vehicles} on this server", "text"
        )
    return source


def store_world(session: Session, body: WorldUpload, settings: Settings) -> WorldRow:
    """Validate and store the upload (or find the same world stored before)."""
    source = parse_upload(body, settings)
    key = upload_key(source.config)
    row = session.scalar(select(WorldRow).where(WorldRow.key == key))
    if row is not None:
        return row
    world = generate_world(source.config, 0)  # positions and kinds: the same for every seed
    row = WorldRow(
        key=key,
        seed=None,
        config=source.config.model_dump(mode="json"),
        n_nodes=world.n_nodes,
        positions=world.positions.tolist(),
        kinds=[k.value for k in world.kinds],
        source=source.format,
        name=body.name or source.name,
        description=source.description or None,
        text=body.text,
        warnings=list(source.warnings),
    )
    session.add(row)
    session.flush()
    return row


def get_world_row(session: Session, world_id: int) -> WorldRow:
    row = session.get(WorldRow, world_id)
    if row is None:
        raise NotFound(f"world {world_id} not found")
    return row


def list_worlds(
    session: Session, uploaded: bool | None, limit: int, offset: int
) -> tuple[list[WorldRow], int]:
    stmt, count = select(WorldRow), select(func.count()).select_from(WorldRow)
    if uploaded is not None:
        where = WorldRow.seed.is_(None) if uploaded else WorldRow.seed.is_not(None)
        stmt, count = stmt.where(where), count.where(where)
    rows = session.scalars(stmt.order_by(WorldRow.id.desc()).limit(limit).offset(offset))
    return list(rows), int(session.scalar(count) or 0)


def world_summary(row: WorldRow) -> WorldSummary:
    cfg = row.config
    return WorldSummary(
        id=row.id,
        source=row.source,
        name=row.name,
        description=row.description,
        seed=row.seed,
        n_nodes=row.n_nodes,
        n_customers=sum(1 for k in row.kinds if k == "customer"),
        n_chargers=sum(1 for k in row.kinds if k == "charger"),
        n_vehicles=int(cfg.get("n_vehicles", WorldConfig().n_vehicles)),
        warnings=list(row.warnings or []),
        created_at=row.created_at,
    )


def world_detail(row: WorldRow) -> WorldDetail:
    layout = WorldConfig.model_validate(row.config).layout if row.config else None
    labels = (
        [str(n.id) for n in layout.ordered()]
        if layout is not None
        else [str(k) for k in range(row.n_nodes)]
    )
    nodes = [
        NodeOut(id=k, kind=kind, x=float(p[0]), y=float(p[1]))
        for k, (kind, p) in enumerate(zip(row.kinds, row.positions, strict=True))
    ]
    return WorldDetail(
        **world_summary(row).model_dump(), config=row.config, nodes=nodes, labels=labels
    )
