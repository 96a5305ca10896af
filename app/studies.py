"""Studies on the database: a grid of ordinary runs, their progress, their statistics.

A study is its spec (:class:`~app.schemas.studies.StudyCreate`) and one link per cell
(population, seed, P_E, replan) to a run created as ``POST /runs`` creates one, so the
supervisor executes it, the API serves it and the dashboard shows it like any other. The
spec's hash is the study's key: the same study asked again is the stored one, and resuming it
requeues only its runs that stopped short (a run resumes from its last stored day), so a
killed study recomputes nothing it had stored. The statistics (:mod:`sim.study`) are computed
from the stored days of the succeeded runs, never from anything a process kept in memory.
"""

from __future__ import annotations

import hashlib
import json
from collections import OrderedDict, defaultdict
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session

from app.db.models import DayRow, RunRow, StudyRow, StudyRunRow, VehicleDayRow
from app.db.session import rowcount
from app.errors import Conflict, InvalidInput, NotFound
from app.execution import lifecycle
from app.execution.lifecycle import ACTIVE, request_cancel
from app.runs import apply_overrides, create_run, resume_run
from app.schemas.runs import RunCreate
from app.schemas.studies import StudyCell, StudyCreate, StudyOut, StudyProgress
from app.settings import Settings
from app.status import RunStatus
from sim.config import RunConfig
from sim.findings import RunOutline
from sim.presets import preset as load_preset
from sim.quality import run_quality
from sim.study import StudyRun, analyse
from sim.world import generate_world

RESUMABLE = (RunStatus.FAILED, RunStatus.CANCELLED, RunStatus.INTERRUPTED)


def study_key(req: StudyCreate) -> str:
    """What the study computes (not how it is analysed: ``max_fail_rate`` is left out)."""
    spec = req.model_dump(mode="json", exclude={"max_fail_rate"})
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def get_study(session: Session, study_id: int) -> StudyRow:
    study = session.get(StudyRow, study_id, populate_existing=True)
    if study is None:
        raise NotFound(f"study {study_id} not found")
    return study


def _base_config(req: StudyCreate) -> RunConfig:
    """The preset with ``config`` and ``days``: a bad field is a 422 before any run exists."""
    try:
        cfg = load_preset(req.preset)
    except ValueError as e:
        raise InvalidInput(str(e).removeprefix("preset: "), "preset") from None
    cfg = apply_overrides(cfg, dict(req.config), "config.")
    return apply_overrides(cfg, {"days": req.days} if req.days is not None else {}, "")


def create_study(session: Session, req: StudyCreate, settings: Settings) -> tuple[StudyRow, bool]:
    """The study of ``req``, and whether it is new. A new one gets its runs, queued; an
    existing one (the same spec) is returned as stored: resume it to go on."""
    n = req.n_cells()
    if n > settings.max_study_runs:
        raise InvalidInput(
            f"{len(req.seeds)} seeds × {len(req.p_e)} P_E × {len(req.replan)} modes × "
            f"{len(req.populations())} populations = {n} runs; at most "
            f"{settings.max_study_runs} per study on this server",
            "seeds",
        )
    base = _base_config(req)
    key = study_key(req)
    existing = session.scalar(select(StudyRow).where(StudyRow.key == key))
    if existing is not None:
        return existing, False
    values = {"key": key, "spec": req.model_dump(mode="json"), "n_runs": 0}
    # two requests for one new study: the second waits for the first's commit and finds it
    dialect = session.get_bind().dialect.name
    insert = postgresql_insert if dialect == "postgresql" else sqlite_insert
    stmt = insert(StudyRow).values(**values).on_conflict_do_nothing(index_elements=["key"])
    if not rowcount(session, stmt):
        return session.scalars(select(StudyRow).where(StudyRow.key == key)).one(), False
    study = session.scalars(select(StudyRow).where(StudyRow.key == key)).one()
    runs: set[int] = set()
    redrawn: dict[int, bool] = {}  # seed → the conditioned world differs from the drawn one
    shared: dict[tuple[int, float, str], int] = {}  # (seed, P_E, replan) → its 'all' run
    for population in req.populations():
        world = dict(req.config.get("world", {}))
        if population == "conditioned":
            world["resample_unreachable"] = True
        for seed in req.seeds:
            if population == "conditioned" and seed not in redrawn:
                cond = base.with_overrides(seed=seed, world=world)
                redrawn[seed] = generate_world(cond.world, seed).draw > 0
            for p_e in req.p_e:
                for replan in req.replan:
                    cell = (seed, p_e, replan)
                    if population == "conditioned" and not redrawn[seed] and cell in shared:
                        run_id = shared[cell]
                    else:
                        body = RunCreate(
                            preset=req.preset,
                            seed=seed,
                            p_e=p_e,
                            replan=replan,
                            days=base.days,
                            config={**req.config, "world": world},
                        )
                        run_id = create_run(session, body, settings).id
                    if population == "all":
                        shared[cell] = run_id
                    runs.add(run_id)
                    session.add(
                        StudyRunRow(
                            study_id=study.id,
                            run_id=run_id,
                            population=population,
                            seed=seed,
                            p_e=p_e,
                            replan=replan,
                        )
                    )
    study.n_runs = len(runs)
    session.flush()
    return study, True


def run_ids(session: Session, study_id: int) -> list[int]:
    """The distinct runs of the study, oldest first."""
    rows = session.scalars(
        select(StudyRunRow.run_id).where(StudyRunRow.study_id == study_id).distinct()
    )
    return sorted(rows)


def resume_study(session: Session, study_id: int) -> list[int]:
    """Requeue every run of the study that stopped short (failed, cancelled, interrupted);
    the ids requeued. Succeeded runs stay as stored."""
    ids = list(
        session.scalars(
            select(RunRow.id)
            .where(RunRow.id.in_(run_ids(session, study_id)))
            .where(RunRow.status.in_([s.value for s in RESUMABLE]))
            .order_by(RunRow.id)  # requeued in the order created (PostgreSQL has no default)
        )
    )
    resumed = []
    for run_id in ids:
        run = session.get(RunRow, run_id, populate_existing=True)
        if run is None:  # deleted meanwhile (DELETE /runs/{id} of a stopped run)
            continue
        try:
            resume_run(session, run)
        except Conflict:  # resumed meanwhile
            continue
        resumed.append(run_id)
    return resumed


def cancel_study(session: Session, study_id: int) -> int:
    """Cancel its active runs (queued ones at once, running ones after their day); how many."""
    ids = list(
        session.scalars(
            select(RunRow.id)
            .where(RunRow.id.in_(run_ids(session, study_id)))
            .where(RunRow.status.in_([s.value for s in ACTIVE]))
            .order_by(RunRow.id)
        )
    )
    n = 0
    for run_id in ids:
        try:
            request_cancel(session, run_id)
            n += 1
        except Conflict:  # stopped meanwhile
            pass
    return n


def delete_study(session: Session, study_id: int) -> None:
    """The study, its runs and their history; refused (409) while any of its runs is active."""
    study = get_study(session, study_id)
    ids = run_ids(session, study.id)
    active = session.scalar(
        select(func.count()).where(RunRow.id.in_(ids), RunRow.status.in_(list(ACTIVE)))
    )
    if active:
        raise Conflict(f"study {study_id} has {active} active runs; cancel it first")
    for run_id in ids:
        lifecycle.delete(session, run_id)
    session.delete(study)


def _progress(session: Session, study: StudyRow) -> tuple[StudyProgress, set[str]]:
    ids = run_ids(session, study.id)
    rows = session.execute(
        select(RunRow.status, RunRow.days_done, RunRow.first_day, RunRow.last_day).where(
            RunRow.id.in_(ids)
        )
    ).all()
    statuses = [r.status for r in rows]
    failed_days = session.scalar(
        select(func.coalesce(func.sum(DayRow.failures), 0)).where(DayRow.run_id.in_(ids))
    )
    days_done = sum(r.days_done for r in rows)
    days_total = sum(r.last_day - r.first_day + 1 for r in rows)
    progress = StudyProgress(
        runs_total=len(rows),
        runs_done=sum(s not in ACTIVE for s in statuses),
        runs_succeeded=statuses.count(RunStatus.SUCCEEDED),
        runs_failed=statuses.count(RunStatus.FAILED),
        runs_active=sum(s in ACTIVE for s in statuses),
        days_done=days_done,
        days_total=days_total,
        failed_vehicle_days=int(failed_days or 0),
        fraction=days_done / days_total if days_total else 1.0,
    )
    return progress, set(statuses)


def study_status(statuses: set[str]) -> str:
    """Running while any run is active; else succeeded if all did, else the worst stop."""
    if statuses & set(ACTIVE):
        return "running"
    for status in ("failed", "interrupted", "cancelled"):
        if status in statuses:
            return status
    return "succeeded"


def _stored_days(
    session: Session, ids: list[int]
) -> tuple[dict[int, list[Any]], dict[int, list[int]]]:
    """Per run: its stored days (in order) and its vehicles' day-1 plans, in two queries."""
    days: dict[int, list[Any]] = defaultdict(list)
    for d in session.execute(
        select(
            DayRow.run_id,
            DayRow.customers_planned,
            DayRow.customers_served,
            DayRow.stranded,
            DayRow.failures,
            DayRow.unservable,
            DayRow.wall_s,
            DayRow.level0,
        )
        .where(DayRow.run_id.in_(ids))
        .order_by(DayRow.run_id, DayRow.day)
    ):
        days[d.run_id].append(d)
    day1: dict[int, list[int]] = defaultdict(list)
    for v in session.execute(
        select(VehicleDayRow.run_id, VehicleDayRow.customers_planned)
        .where(VehicleDayRow.run_id.in_(ids), VehicleDayRow.day == 1)
        .order_by(VehicleDayRow.run_id, VehicleDayRow.vehicle)
    ):
        day1[v.run_id].append(v.customers_planned)
    return days, day1


def _outline(rows: list[Any], day1: list[int]) -> RunOutline:
    return RunOutline(
        planned=[d.customers_planned for d in rows],
        day1=day1,
        strands=[d.stranded for d in rows],
        failures=[d.failures for d in rows],
        served=[d.customers_served for d in rows],
    )


def study_runs(session: Session, study_id: int) -> list[StudyRun]:
    """The study's succeeded runs as the statistics read them, from their stored days."""
    cells = session.execute(
        select(StudyRunRow, RunRow.config)
        .join(RunRow, RunRow.id == StudyRunRow.run_id)
        .where(StudyRunRow.study_id == study_id, RunRow.status == RunStatus.SUCCEEDED)
        .order_by(StudyRunRow.id)
    ).all()
    days, day1 = _stored_days(session, sorted({c.StudyRunRow.run_id for c in cells}))
    return [
        StudyRun(
            seed=c.StudyRunRow.seed,
            p_e=c.StudyRunRow.p_e,
            replan=c.StudyRunRow.replan,
            population=c.StudyRunRow.population,
            outline=_outline(days[c.StudyRunRow.run_id], day1[c.StudyRunRow.run_id]),
            n_vehicles=int(c.config["world"]["n_vehicles"]),
            wall_s=sum(d.wall_s for d in days[c.StudyRunRow.run_id]),
        )
        for c in cells
    ]


def _level0_totals(rows: list[Any]) -> dict[str, Any] | None:
    """A run's Level 0 totals over its stored days (:func:`sim.quality.run_quality`); None
    if any day was stored without its record (before migration 0007): unknown, not zero."""
    if not rows or any(d.level0 is None for d in rows):
        return None
    return run_quality(d.level0 for d in rows)


def study_table(session: Session, study_id: int) -> list[dict[str, Any]]:
    """One row per cell, whatever its run's status (study.csv, study.json): what it planned,
    served, failed and ran out of charge per day so far, its first failed day, the customers
    out of reach on day 1, and Level 0's totals: what ``hierctl study compare`` pairs."""
    cells = study_cells(session, study_id)
    ids = sorted({c.run_id for c in cells})
    days, _ = _stored_days(session, ids)
    vehicles = {
        r.id: r.config["world"]["n_vehicles"]
        for r in session.execute(select(RunRow.id, RunRow.config).where(RunRow.id.in_(ids)))
    }
    table = []
    for c in cells:
        rows = days[c.run_id]
        first = next((i + 1 for i, d in enumerate(rows) if d.failures), None)
        n_veh = vehicles.get(c.run_id)
        table.append(
            {
                **c.model_dump(),
                "n_vehicles": None if n_veh is None else int(n_veh),
                "served_per_day": [d.customers_served for d in rows],
                "planned_per_day": [d.customers_planned for d in rows],
                "failures_per_day": [d.failures for d in rows],
                "strands_per_day": [d.stranded for d in rows],
                "failed_vehicle_days": sum(d.failures for d in rows),
                "first_failure_day": first,
                "unreachable_day1": len(rows[0].unservable) if rows else None,
                "level0": _level0_totals(rows),
                "wall_s": round(sum(d.wall_s for d in rows), 3),
            }
        )
    return table


_STATS_CACHE: OrderedDict[tuple[Any, ...], dict[str, Any]] = OrderedDict()
_STATS_CACHE_SIZE = 32


def study_stats(
    session: Session, study: StudyRow, max_fail_rate: float | None = None
) -> dict[str, Any]:
    """:func:`sim.study.analyse` over the succeeded runs; ``complete`` if all succeeded.

    Cached per (study, its succeeded runs and their days, threshold): a dashboard polling a
    running study recomputes only when a run has finished (bounded work per request)."""
    limit = max_fail_rate if max_fail_rate is not None else study.spec.get("max_fail_rate")
    done = session.execute(
        select(func.count(), func.coalesce(func.sum(RunRow.days_done), 0), func.max(RunRow.id))
        .select_from(StudyRunRow)
        .join(RunRow, RunRow.id == StudyRunRow.run_id)
        .where(StudyRunRow.study_id == study.id, RunRow.status == RunStatus.SUCCEEDED)
    ).one()
    key = (session.get_bind().engine.url, study.id, study.key, tuple(done), limit)
    if key in _STATS_CACHE:
        _STATS_CACHE.move_to_end(key)
        return _STATS_CACHE[key]
    runs = study_runs(session, study.id)
    n_cells = session.scalar(select(func.count()).where(StudyRunRow.study_id == study.id))
    stats = {
        "complete": len(runs) == n_cells,  # cells, not runs: a shared run fills two
        "cells_analysed": len(runs),
        **analyse(runs, max_fail_rate=limit),
    }
    _STATS_CACHE[key] = stats
    while len(_STATS_CACHE) > _STATS_CACHE_SIZE:
        _STATS_CACHE.popitem(last=False)
    return stats


def study_out(session: Session, study: StudyRow, *, with_stats: bool = True) -> StudyOut:
    progress, statuses = _progress(session, study)
    return StudyOut(
        id=study.id,
        status=study_status(statuses),
        spec=study.spec,
        progress=progress,
        created_at=study.created_at,
        stats=study_stats(session, study) if with_stats else None,
    )


def study_cells(session: Session, study_id: int) -> list[StudyCell]:
    rows = session.execute(
        select(StudyRunRow, RunRow.status, RunRow.days_done)
        .join(RunRow, RunRow.id == StudyRunRow.run_id)
        .where(StudyRunRow.study_id == study_id)
        .order_by(StudyRunRow.id)
    ).all()
    return [
        StudyCell(
            population=r.StudyRunRow.population,
            seed=r.StudyRunRow.seed,
            p_e=r.StudyRunRow.p_e,
            replan=r.StudyRunRow.replan,
            run_id=r.StudyRunRow.run_id,
            status=r.status,
            days_done=r.days_done,
        )
        for r in rows
    ]


def study_span_s(session: Session, study_id: int) -> float | None:
    """Seconds from its first run's start to its last run's end (None before both exist)."""
    first, last = session.execute(
        select(func.min(RunRow.started_at), func.max(RunRow.finished_at)).where(
            RunRow.id.in_(run_ids(session, study_id))
        )
    ).one()
    if first is None or last is None:
        return None
    return round((last - first).total_seconds(), 1)


def list_studies(session: Session, limit: int, offset: int) -> tuple[list[StudyRow], int]:
    rows = session.scalars(
        select(StudyRow).order_by(StudyRow.id.desc()).limit(limit).offset(offset)
    )
    return list(rows), int(session.scalar(select(func.count()).select_from(StudyRow)) or 0)
