"""Run lifecycle on the database: create, extend, resume, cancel, delete, recover.

No simulation happens here: these functions only change rows; the executor is handed the
ids of runs that became ``queued``. Bad input raises :class:`app.errors.InvalidInput`
naming the field, unknown ids :class:`NotFound`, conflicting actions :class:`Conflict`.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterable
from typing import Any

from pydantic import ValidationError
from sqlalchemy import delete, func, select, update
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from app.db.models import (
    ACTIVE_STATUSES,
    DB_INT_MAX,
    EdgeObservationRow,
    EventRow,
    RunRow,
    WorldRow,
    utcnow,
)
from app.errors import Conflict, InvalidInput, NotFound
from app.schemas.runs import Progress, RunCreate, RunOut
from app.settings import Settings
from sim.config import RunConfig, validation_message
from sim.presets import preset as load_preset
from sim.world import generate_world

_TOP_LEVEL = ("seed", "days", "p_e", "replan")


def get_run(session: Session, run_id: int) -> RunRow:
    run = session.get(RunRow, run_id)
    if run is None:
        raise NotFound(f"run {run_id} not found")
    return run


def run_out(run: RunRow) -> RunOut:
    total = run.last_day - run.first_day + 1
    return RunOut(
        id=run.id,
        status=run.status,  # type: ignore[arg-type]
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
        cancel_requested=run.cancel_requested,
        error=run.error,
        config=run.config,
        created_at=run.created_at,
        started_at=run.started_at,
        finished_at=run.finished_at,
    )


def _apply(cfg: RunConfig, changes: dict[str, Any], prefix: str) -> RunConfig:
    """``cfg`` with ``changes``; an invalid value is a 422 naming ``prefix`` + the field."""
    try:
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


def world_key(cfg: RunConfig) -> str:
    blob = json.dumps(
        {"world": cfg.world.model_dump(mode="json"), "seed": cfg.seed}, sort_keys=True
    )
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
        session.execute(insert(WorldRow).values(**values).on_conflict_do_nothing(["key"]))
        return session.scalars(select(WorldRow).where(WorldRow.key == key)).one()
    row = WorldRow(**values)
    session.add(row)
    session.flush()
    return row


def create_run(session: Session, req: RunCreate, settings: Settings) -> RunRow:
    """Validate the request, store the run as ``queued`` (and the inherited history)."""
    source: RunRow | None = None
    if req.continue_from is not None:
        source = session.get(RunRow, req.continue_from)
        if source is None:
            raise InvalidInput(f"no run {req.continue_from}", "continue_from")
        if source.status in ACTIVE_STATUSES:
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
    else:
        name = req.preset or "paper"
        try:
            base = load_preset(name)
        except ValueError as e:
            raise InvalidInput(str(e).removeprefix("preset: "), "preset") from None
    cfg = _apply(base, dict(req.config), "config.")
    top = {k: getattr(req, k) for k in _TOP_LEVEL if getattr(req, k) is not None}
    cfg = _apply(cfg, top, "")
    if source is not None and (cfg.seed != base.seed or cfg.world != base.world):
        raise InvalidInput(
            f"run {source.id} is on another world: keep its seed ({base.seed}) and world config",
            "continue_from",
        )
    _check_caps(cfg, settings)
    world = _world_row(session, cfg)
    first = 1 if source is None else source.first_day + source.days_done
    run = RunRow(
        world_id=world.id,
        status="queued",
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
    session.add(run)
    session.flush()
    if source is not None:
        inherited = session.scalars(
            select(EdgeObservationRow)
            .where(EdgeObservationRow.run_id == source.id)
            .order_by(EdgeObservationRow.id)
        )
        session.add_all(
            EdgeObservationRow(
                run_id=run.id,
                day=o.day,
                vehicle=o.vehicle,
                i=o.i,
                j=o.j,
                from_node=o.from_node,
                to_node=o.to_node,
                time=o.time,
                energy=o.energy,
                arrival_time=o.arrival_time,
                inherited=True,
                source_run_id=o.source_run_id if o.inherited else source.id,
            )
            for o in inherited
        )
    session.add(EventRow(run_id=run.id, kind="queued", day=None, data={"status": "queued"}))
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


def _requeue(session: Session, run: RunRow, action: str, **values: Any) -> None:
    """queued again, guarded: only from a stopped status (atomic against a worker)."""
    n = session.execute(
        update(RunRow)
        .where(RunRow.id == run.id, RunRow.status.not_in(ACTIVE_STATUSES))
        .values(status="queued", cancel_requested=False, claim=None, error=None, **values)
    ).rowcount
    if not n:
        raise Conflict(f"run {run.id} is {run.status}; {action} it once it has stopped")
    session.add(EventRow(run_id=run.id, kind="queued", day=None, data={"action": action}))


def extend_run(session: Session, run: RunRow, days: int, settings: Settings) -> None:
    total = run.last_day + days - run.first_day + 1
    if total > settings.max_days:
        raise InvalidInput(
            f"the run would have {total} days; at most {settings.max_days} on this server",
            "days",
        )
    if run.status in ACTIVE_STATUSES:
        raise Conflict(f"run {run.id} is {run.status}; extend it once it has stopped")
    # the stored config says how many days the run has, as a fresh run's does
    _requeue(
        session, run, "extend", last_day=run.last_day + days, config={**run.config, "days": total}
    )


def resume_run(session: Session, run: RunRow) -> None:
    if run.status in ACTIVE_STATUSES or run.status == "succeeded":
        raise Conflict(
            f"run {run.id} is {run.status}; only an interrupted, cancelled or failed run resumes"
            + (" (extend a succeeded run)" if run.status == "succeeded" else "")
        )
    _requeue(session, run, "resume")


def cancel_run(session: Session, run: RunRow) -> None:
    """A queued run is cancelled at once; a running one at the end of its current day."""
    n = session.execute(
        update(RunRow)
        .where(RunRow.id == run.id, RunRow.status == "queued")
        .values(status="cancelled", finished_at=utcnow())
    ).rowcount
    if n:
        session.add(
            EventRow(run_id=run.id, kind="run_finished", day=None, data={"status": "cancelled"})
        )
        return
    n = session.execute(
        update(RunRow)
        .where(RunRow.id == run.id, RunRow.status == "running")
        .values(cancel_requested=True)
    ).rowcount
    if not n:
        session.refresh(run)
        raise Conflict(f"run {run.id} is {run.status}; nothing to cancel")


def delete_run(session: Session, run: RunRow) -> None:
    if run.status in ACTIVE_STATUSES:
        raise Conflict(f"run {run.id} is {run.status}; cancel it before deleting it")
    # guarded like a requeue: a resume committed since the check keeps the run
    n = session.execute(
        delete(RunRow).where(RunRow.id == run.id, RunRow.status.not_in(ACTIVE_STATUSES))
    ).rowcount
    if not n:
        session.refresh(run)
        raise Conflict(f"run {run.id} is {run.status}; cancel it before deleting it")


def interrupt_dead_workers(session: Session, run_ids: Iterable[int]) -> list[int]:
    """Runs whose worker process died (a crash in a solver, the OOM killer) → interrupted.

    Only for runs of this server's own pool (their pids are on this host). The update is
    guarded by the claim, so a run that finished meanwhile is left alone.
    """
    ids = list(run_ids)
    if not ids:
        return []
    rows = session.execute(
        select(
            RunRow.id, RunRow.claim, RunRow.worker_pid, RunRow.first_day, RunRow.days_done
        ).where(RunRow.id.in_(ids), RunRow.status == "running")
    ).all()
    dead = []
    for run_id, claim, pid, first, done in rows:
        if pid is None or _alive(pid):
            continue
        n = session.execute(
            update(RunRow)
            .where(RunRow.id == run_id, RunRow.claim == claim, RunRow.status == "running")
            .values(
                status="interrupted",
                claim=None,
                error=f"the worker process (pid {pid}) died during day {first + done}; "
                "POST .../resume",
            )
        ).rowcount
        if n:
            session.add(
                EventRow(
                    run_id=run_id,
                    kind="run_finished",
                    day=None,
                    data={"status": "interrupted", "reason": "worker died"},
                )
            )
            dead.append(run_id)
    return dead


def run_statuses(session: Session, run_ids: Iterable[int]) -> dict[int, str]:
    """Status of each run that exists."""
    ids = list(run_ids)
    if not ids:
        return {}
    rows = session.execute(select(RunRow.id, RunRow.status).where(RunRow.id.in_(ids)))
    return {run_id: status for run_id, status in rows}


def run_status(session: Session, run_id: int) -> str | None:
    """The run's status, None if it does not exist."""
    return session.scalar(select(RunRow.status).where(RunRow.id == run_id))


def _settle_claimed(
    session: Session, run_id: int, claim: str, status: str, error: str | None, event: dict
) -> str | None:
    """End a run still ``running`` under ``claim`` whose worker cannot finish it: ``status``
    with ``error`` (``interrupted`` keeps no finish time: it resumes), or ``cancelled`` if a
    cancel was requested. Guarded by the claim: a run claimed again since is left alone.
    Returns the new status, None if nothing changed."""
    ours = (RunRow.id == run_id, RunRow.claim == claim, RunRow.status == "running")
    cancel = session.scalar(select(RunRow.cancel_requested).where(*ours))
    if cancel is None:
        return None
    if cancel:
        status, error, event = "cancelled", None, {}
    n = session.execute(
        update(RunRow)
        .where(*ours)
        .values(
            status=status,
            claim=None,
            cancel_requested=False,
            finished_at=None if status == "interrupted" else utcnow(),
            error=error,
        )
    ).rowcount
    if not n:
        return None
    session.add(
        EventRow(run_id=run_id, kind="run_finished", day=None, data={"status": status, **event})
    )
    return status


def settle_unrecorded(session: Session, run_id: int, claim: str, reason: str) -> str | None:
    """A run whose worker could not write to the database → ``interrupted`` (resumable from
    its last stored day), or ``cancelled`` if a cancel was requested."""
    error = f"the worker could not write to the database ({reason}); POST .../resume"
    return _settle_claimed(
        session, run_id, claim, "interrupted", error, {"reason": "database write failed"}
    )


def running_days(
    session: Session, run_ids: Iterable[int]
) -> dict[int, tuple[str, int, int | None]]:
    """(claim, the day in progress, worker pid) of each of ``run_ids`` that is ``running``."""
    ids = list(run_ids)
    if not ids:
        return {}
    rows = session.execute(
        select(
            RunRow.id, RunRow.claim, RunRow.first_day, RunRow.days_done, RunRow.worker_pid
        ).where(RunRow.id.in_(ids), RunRow.status == "running")
    )
    return {run_id: (claim, first + done, pid) for run_id, claim, first, done, pid in rows}


def fail_stalled(session: Session, run_id: int, claim: str, reason: str) -> str | None:
    """A run whose day has taken longer than the day timeout (``reason`` says how long) →
    ``failed`` (resumable), or ``cancelled`` if a cancel was requested: a hung worker never
    reaches its between-days cancel check."""
    error = f"{reason}; POST .../resume"
    return _settle_claimed(session, run_id, claim, "failed", error, {"error": reason})


def fail_unclaimed(session: Session, run_id: int, attempts: int, reason: str) -> bool:
    """A queued run that could not be claimed ``attempts`` times → ``failed`` (resumable)."""
    n = session.execute(
        update(RunRow)
        .where(RunRow.id == run_id, RunRow.status == "queued")
        .values(
            status="failed",
            finished_at=utcnow(),
            error=f"could not be claimed in {attempts} attempts: the database was unavailable "
            f"({reason}); POST .../resume",
        )
    ).rowcount
    if n:
        session.add(
            EventRow(run_id=run_id, kind="run_finished", day=None, data={"status": "failed"})
        )
    return bool(n)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def mark_interrupted(session: Session, only: Iterable[int] | None = None) -> list[int]:
    """Active runs whose worker is gone become ``interrupted`` (resumable).

    On start: every queued or running run (a dead server left them); on shutdown: ``only``
    the runs this server handed to its pool.
    """
    stmt = select(RunRow.id).where(RunRow.status.in_(ACTIVE_STATUSES))
    if only is not None:
        stmt = stmt.where(RunRow.id.in_(list(only)))
    ids = list(session.scalars(stmt))
    if ids:
        session.execute(
            update(RunRow)
            .where(RunRow.id.in_(ids))
            .values(
                status="interrupted",
                claim=None,
                cancel_requested=False,
                error="the server stopped before the run finished; POST .../resume",
            )
        )
        session.add_all(
            EventRow(run_id=i, kind="run_finished", day=None, data={"status": "interrupted"})
            for i in ids
        )
    return ids
