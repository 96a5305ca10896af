"""Run lifecycle on the database: create, extend, resume, cancel, delete, recover.

No simulation happens here: these functions only change rows, each status change one
transition of the state machine (app/execution/lifecycle.py); the supervisor hands the runs
that became ``queued`` to the cluster (app/execution/cluster.py). Bad input raises
:class:`app.errors.InvalidInput` naming the field, unknown ids :class:`NotFound`, conflicting
actions :class:`Conflict`.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, Literal

from pydantic import ValidationError
from sqlalchemy import case, func, insert, literal, select, true
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session, object_session

from app.db.models import (
    DB_INT_MAX,
    BigInt,
    DayRow,
    EdgeObservationRow,
    RunRow,
    WorldRow,
)
from app.errors import Conflict, InvalidInput, NotFound, public_reason
from app.execution import lifecycle
from app.execution.lifecycle import ACTIVE
from app.run_limits import check_run
from app.schemas.runs import Progress, RunCreate, RunOut
from app.settings import Settings
from app.status import RunStatus
from sim.config import RunConfig, validation_message
from sim.presets import preset as load_preset
from sim.world import generate_world

_TOP_LEVEL = ("seed", "days", "p_e", "replan")


def get_run(session: Session, run_id: int) -> RunRow:
    """The run as stored now (re-read: a request that changed it reads what it committed)."""
    run = session.get(RunRow, run_id, populate_existing=True)
    if run is None:
        raise NotFound(f"run {run_id} not found")
    return run


def outcomes(session: Session, ids: list[int]) -> dict[int, tuple[int, float | None]]:
    """Per run: failed vehicle-days and the lowest actual SOC over its stored days, in one
    query for a page of runs (the list shows them: a failure must not hide behind a status)."""
    if not ids:
        return {}
    rows = session.execute(
        select(DayRow.run_id, func.sum(DayRow.failures), func.min(DayRow.min_soc_actual))
        .where(DayRow.run_id.in_(ids))
        .group_by(DayRow.run_id)
    )
    return {rid: (int(n or 0), low) for rid, n, low in rows}


def run_out(run: RunRow, outcome: tuple[int, float | None] | None = None) -> RunOut:
    """The wire form; ``outcome`` as :func:`outcomes` gives it, read here when not given."""
    if outcome is None:
        session = object_session(run)
        outcome = outcomes(session, [run.id]).get(run.id) if session else None
    failed, lowest = outcome or (0, None)
    total = run.last_day - run.first_day + 1
    return RunOut(
        id=run.id,
        status=run.status,
        preset=run.preset,
        seed=run.seed,
        p_e=run.p_e,
        replan=run.replan,
        world_id=run.world_id,
        continue_from=run.continue_from_id,
        progress=Progress(
            days_done=run.days_done,
            days_total=total,
            first_day=run.first_day,
            last_day=run.last_day,
            last_day_done=run.first_day + run.days_done - 1 if run.days_done else None,
            fraction=run.days_done / total if total else 1.0,
        ),
        failed_vehicle_days=failed,
        lowest_soc=lowest,
        cancel_requested=run.cancel_requested,
        error=public_reason(run.error),
        config=run.config,
        created_at=run.created_at,
        started_at=run.started_at,
        finished_at=run.finished_at,
    )


def apply_overrides(cfg: RunConfig, changes: dict[str, Any], prefix: str) -> RunConfig:
    """``cfg`` with ``changes``; an invalid value is a 422 naming ``prefix`` + the field."""
    try:
        cfg.check_overrides_strict(changes)
        return cfg.with_overrides(**changes)
    except ValidationError as e:
        msg = validation_message(e)
    except (ValueError, TypeError) as e:
        msg = str(e)
    field, sep, reason = msg.partition(": ")
    if not sep or " " in field:
        raise InvalidInput(msg, prefix.rstrip(".") or None) from None
    raise InvalidInput(reason, prefix + field) from None


def _check_caps(cfg: RunConfig, settings: Settings) -> None:
    w = cfg.world
    if cfg.seed > DB_INT_MAX:  # the config may carry its own seed
        raise InvalidInput(f"must be ≤ {DB_INT_MAX} (stored as a 64-bit integer)", "seed")
    if cfg.days > settings.max_days:
        raise InvalidInput(f"at most {settings.max_days} days per run on this server", "days")
    if w.n_customers > settings.max_customers:
        raise InvalidInput(
            f"at most {settings.max_customers} customers on this server",
            "config.world.n_customers",
        )
    if w.n_vehicles > settings.max_vehicles:
        raise InvalidInput(
            f"at most {settings.max_vehicles} vehicles on this server", "config.world.n_vehicles"
        )
    check_run(cfg, settings)


def world_key(cfg: RunConfig) -> str:
    world = cfg.world.model_dump(mode="json")
    if not world["resample_unreachable"]:  # as before the option: stored keys stay valid
        del world["resample_unreachable"], world["resample_attempts"]
    if world["layout"] is None:  # as before layouts: stored keys stay valid
        del world["layout"]
    blob = json.dumps({"world": world, "seed": cfg.seed}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def _world_row(session: Session, cfg: RunConfig) -> WorldRow:
    key = world_key(cfg)
    row = session.scalar(select(WorldRow).where(WorldRow.key == key))
    if row is not None:
        return row
    w = generate_world(cfg.world, cfg.seed)
    values = {
        "key": key,
        "seed": cfg.seed,
        "config": cfg.world.model_dump(mode="json"),
        "n_nodes": w.n_nodes,
        "positions": w.positions.tolist(),
        "kinds": [k.value for k in w.kinds],
    }
    # Two requests may store the same new world at once: the second must find the first's
    # row, not fail on the unique key (a SAVEPOINT would need pysqlite's BEGIN workaround)
    dialect = session.get_bind().dialect.name
    if dialect in ("sqlite", "postgresql"):
        insert = sqlite_insert if dialect == "sqlite" else postgresql_insert
        session.execute(
            insert(WorldRow).values(**values).on_conflict_do_nothing(index_elements=["key"])
        )
        return session.scalars(select(WorldRow).where(WorldRow.key == key)).one()
    row = WorldRow(**values)
    session.add(row)
    session.flush()
    return row


def _stored_world(session: Session, req: RunCreate) -> WorldRow:
    """The world of ``req.world_id``: it replaces a preset's world, so no preset or world
    overrides beside it (a changed world is another world: upload it)."""
    if req.preset is not None:
        raise InvalidInput("give a preset or a world_id, not both", "preset")
    if "world" in req.config:
        raise InvalidInput(
            f"the world is world {req.world_id}'s; upload a changed world instead", "config.world"
        )
    stored = session.get(WorldRow, req.world_id)
    if stored is None:
        raise InvalidInput(f"no world {req.world_id} (GET /worlds lists them)", "world_id")
    return stored


def create_run(session: Session, req: RunCreate, settings: Settings) -> RunRow:
    """Validate the request, store the run as ``queued`` (and the inherited history)."""
    source: RunRow | None = None
    stored: WorldRow | None = None
    if req.continue_from is not None and req.world_id is not None:
        raise InvalidInput(
            "a continuation runs on its source's world; leave world_id out", "world_id"
        )
    if req.continue_from is not None:
        source = session.get(RunRow, req.continue_from)
        if source is None:
            raise InvalidInput(f"no run {req.continue_from}", "continue_from")
        if source.status in ACTIVE:
            raise Conflict(
                f"run {source.id} is {source.status}; continue from it once it has stopped",
                "continue_from",
            )
        if req.preset is not None and req.preset != source.preset:
            raise InvalidInput(
                f"a continuation runs on its source's config (preset {source.preset!r}); "
                "leave preset out",
                "preset",
            )
        base = RunConfig.model_validate(source.config)
        name = source.preset
    elif req.world_id is not None:
        stored = _stored_world(session, req)
        base = load_preset("paper").with_overrides(
            world=stored.config, **({} if stored.seed is None else {"seed": stored.seed})
        )
        name = f"world:{stored.id}"
    else:
        name = req.preset or "paper"
        try:
            base = load_preset(name)
        except ValueError as e:
            raise InvalidInput(str(e).removeprefix("preset: "), "preset") from None
    cfg = apply_overrides(base, dict(req.config), "config.")
    top = {k: getattr(req, k) for k in _TOP_LEVEL if getattr(req, k) is not None}
    cfg = apply_overrides(cfg, top, "")
    if source is not None and (cfg.seed != base.seed or cfg.world != base.world):
        raise InvalidInput(
            f"run {source.id} is on another world: keep its seed ({base.seed}) and world config",
            "continue_from",
        )
    if stored is not None and stored.seed is not None and cfg.seed != stored.seed:
        raise InvalidInput(
            f"world {stored.id} was generated with seed {stored.seed}; leave seed out", "seed"
        )
    _check_caps(cfg, settings)
    # a continuation stays on its source's world, a run on a stored world on that one
    world = source.world if source is not None else stored or _world_row(session, cfg)
    first = 1 if source is None else source.first_day + source.days_done
    run = RunRow(
        world_id=world.id,
        preset=name,
        seed=cfg.seed,
        p_e=cfg.p_e,
        replan=cfg.replan,
        config=cfg.model_dump(mode="json"),
        first_day=first,
        last_day=first + cfg.days - 1,
        days_done=0,
        continue_from_id=None if source is None else source.id,
    )
    lifecycle.create_queued(session, run)  # the row and its "queued" event
    if source is not None:  # the source's observations, in one INSERT ... SELECT
        o = EdgeObservationRow
        copied = ("day", "vehicle", "i", "j", "from_node", "to_node", "time", "energy",
                  "arrival_time")  # fmt: skip
        origin = case((o.inherited, o.source_run_id), else_=literal(source.id, BigInt))
        rows = select(literal(run.id, BigInt), *(getattr(o, c) for c in copied), true(), origin)
        session.execute(
            insert(o).from_select(
                ["run_id", *copied, "inherited", "source_run_id"],
                rows.where(o.run_id == source.id).order_by(o.id),
            )
        )
    return run


def list_runs(
    session: Session, status: str | None, limit: int, offset: int
) -> tuple[list[RunRow], int]:
    stmt = select(RunRow)
    count = select(func.count()).select_from(RunRow)
    if status is not None:
        stmt = stmt.where(RunRow.status == status)
        count = count.where(RunRow.status == status)
    rows = session.scalars(stmt.order_by(RunRow.id.desc()).limit(limit).offset(offset))
    return list(rows), int(session.scalar(count) or 0)


def _requeue(
    session: Session, run: RunRow, action: Literal["resume", "extend"], **values: Any
) -> None:
    """queued again (a new generation of tasks), as read: an extension read before another
    one committed is a 409."""
    lifecycle.requeue(session, run.id, action, last_day=run.last_day, changes=values)


def extend_run(session: Session, run: RunRow, days: int, settings: Settings) -> None:
    total = run.last_day + days - run.first_day + 1
    if total > settings.max_days:
        raise InvalidInput(
            f"the run would have {total} days; at most {settings.max_days} on this server",
            "days",
        )
    check_run(RunConfig.model_validate(run.config), settings, days=total)
    # the stored config says how many days the run has, as a fresh run's does
    _requeue(
        session, run, "extend", last_day=run.last_day + days, config={**run.config, "days": total}
    )


def resume_run(session: Session, run: RunRow) -> None:
    if run.status == RunStatus.SUCCEEDED:
        raise Conflict(f"run {run.id} succeeded: extend it to run more days")
    _requeue(session, run, "resume")


def delete_run(session: Session, run_id: int) -> None:
    """The run and its history; refused (409) while it is queued or running."""
    lifecycle.delete(session, run_id)
