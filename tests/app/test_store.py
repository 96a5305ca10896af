"""The history written for a real engine day restores the learning state exactly, on SQLite
and on PostgreSQL; timestamps are aware UTC instants on both."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import numpy as np
import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import StatementError

from app.db import store
from app.db.migrate import upgrade
from app.db.models import (
    DB_INT_MAX,
    DayRow,
    EdgeObservationRow,
    EventRow,
    PlanRow,
    RunRow,
    TraceRow,
    WorldRow,
    utcnow,
)
from app.db.session import make_engine, make_session_factory
from app.execution.history import restore_history
from sim.config import RunConfig
from sim.engine import Engine
from tests.app.stored_history import store_days
from tests.db_backends import BACKENDS, fresh_database
from tests.worlds import TINY_WORLD


@pytest.fixture(
    scope="module",
    params=[(b, d) for b in BACKENDS for d in (False, True)],
    ids=lambda p: f"{p[0]}-{'directed' if p[1] else 'undirected'}",
)
def stored(tmp_path_factory, request):
    """Two real engine days, each written in one transaction (SA1 edges undirected, then
    directed: R_ij and R_ji learned apart, stored apart), in a database of their own."""
    backend, directed = request.param
    with fresh_database(backend, tmp_path_factory.mktemp("store")) as url:
        upgrade(url)
        db = make_engine(url)
        try:
            yield _two_days(make_session_factory(db), directed)
        finally:
            db.dispose()


def _two_days(factory, directed: bool):
    """(factory, run id, engine) after two engine days stored one transaction each."""
    cfg = RunConfig(
        days=2, seed=1, world=TINY_WORLD, focus_edge=(0, 1), level1={"directed": directed}
    )
    return (factory, *store_days(factory, cfg, 2))


def test_every_day_is_stored(stored) -> None:
    factory, run_id, _ = stored
    with factory() as s:
        assert list(s.scalars(select(DayRow.day).where(DayRow.run_id == run_id))) == [1, 2]
        n_plans = s.scalar(select(func.count()).select_from(PlanRow))
        assert n_plans >= 4  # a day-start plan per vehicle and day
        tr = s.scalar(select(TraceRow).where(TraceRow.day == 1, TraceRow.vehicle == 0))
        cols = store.unpack_trace(tr.data)
        assert set(cols) == set(store.TRACE_FIELDS)
        assert len(cols["t"]) == tr.n_steps > 10


def test_stored_observations_are_the_engines(stored) -> None:
    factory, run_id, engine = stored
    with factory() as s:
        rows = store.observations(s, run_id)
    mine = sorted((o.day, o.vehicle, o.i, o.j, o.time, o.energy) for o in rows)
    theirs = sorted(
        (d, v, rec.i, rec.j, t, e)
        for rec in engine.edges.values()
        for d, v, t, e in rec.observations
    )
    assert mine == theirs


def test_restored_history_gives_the_same_models(stored) -> None:
    factory, run_id, engine = stored
    with factory() as s:
        obs = store.observations(s, run_id)
        trs = store.traces(s, run_id)
    fresh = Engine(engine.config)
    n = restore_history(fresh, obs, trs)
    assert n == len(obs) > 0
    a, b = engine.sa1.model(), fresh.sa1.model()
    for name in ("time_lo", "time_hi", "energy_lo", "energy_hi", "counts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # SA0's α̂ replayed from the stored traces, per vehicle and directed edge
    n_nodes = engine.world.n_nodes
    pairs = [(i, j) for i in range(n_nodes) for j in range(n_nodes) if i != j]
    learned = 0
    for old, new in zip(engine.agents, fresh.agents, strict=True):
        for e in pairs:
            assert new.sa0.measured(e) == pytest.approx(old.sa0.measured(e), rel=1e-12), e
            assert new.sa0.alpha_hat(e) == pytest.approx(old.sa0.alpha_hat(e), rel=1e-12), e
            learned += bool(old.sa0.measured(e))
    assert learned > 0
    # DM0's safe sets: the same trajectories per edge, up to the arrival speed the trace
    # stores as 0 (the engine declared arrival at v ≤ stop_speed)
    tol = engine.config.level0.stop_speed + 1e-9
    for old, new in zip(engine.agents, fresh.agents, strict=True):
        assert old.dm0.safe_sets.keys() == new.dm0.safe_sets.keys()
        for e, ss in old.dm0.safe_sets.items():
            rs = new.dm0.safe_sets[e]
            assert rs.length == pytest.approx(ss.length)
            assert len(rs.trajectories) == len(ss.trajectories) > 0
            for x, y in zip(ss.trajectories, rs.trajectories, strict=True):
                np.testing.assert_allclose(x.inputs, y.inputs, rtol=0, atol=1e-12)
                np.testing.assert_allclose(x.states[:-1], y.states[:-1], rtol=0, atol=1e-9)
                np.testing.assert_allclose(x.states[-1], y.states[-1], rtol=0, atol=tol)
    # hence the next day's plan is the same
    pa = engine.dm1.plan(engine.problem, a)
    pb = fresh.dm1.plan(fresh.problem, b)
    assert [p.nodes for p in pa.plans] == [p.nodes for p in pb.plans]


def test_observations_of_a_run_go_with_it(stored) -> None:
    factory, run_id, _ = stored
    with factory.begin() as s:
        s.delete(s.get(RunRow, run_id))
    with factory() as s:
        assert s.scalar(select(func.count()).select_from(EdgeObservationRow)) == 0
        assert s.scalar(select(func.count()).select_from(TraceRow)) == 0


@pytest.fixture
def migrated(db_url):
    """A session factory on an upgraded, empty database of each backend."""
    upgrade(db_url)
    db = make_engine(db_url)
    yield make_session_factory(db)
    db.dispose()


def test_a_created_run_is_stored_with_aware_utc_timestamps(migrated) -> None:
    """POST /runs' path below the API: the world row (an upsert on its key: PostgreSQL's
    ON CONFLICT needed index_elements) and the run; what comes back is aware UTC."""
    from app.runs import create_run, run_out
    from app.schemas.runs import RunCreate
    from app.settings import Settings

    before = utcnow()
    with migrated.begin() as s:
        ids = [create_run(s, RunCreate(preset="small", days=1), Settings()).id for _ in range(2)]
        big = create_run(s, RunCreate(preset="small", days=1, seed=DB_INT_MAX), Settings())
    with migrated() as s:
        runs = [s.get(RunRow, i) for i in ids]
        assert runs[0].world_id == runs[1].world_id  # the second found the first's world
        assert s.get(RunRow, big.id).seed == DB_INT_MAX  # BIGINT on PostgreSQL
        for run in runs:
            assert run.status == "queued" and run.generation == 0 and run.attempt == 0
            assert run.created_at.tzinfo is UTC and before <= run.created_at <= utcnow()
            assert run.updated_at.tzinfo is UTC and run.started_at is None
        world = s.get(WorldRow, runs[0].world_id)
        assert world.created_at.tzinfo is UTC
        body = run_out(runs[0]).model_dump_json()
    assert f'"created_at":"{runs[0].created_at.isoformat()}"' in body
    assert runs[0].created_at.isoformat().endswith("+00:00")


def test_timestamps_are_instants_whatever_the_offset_given(migrated) -> None:
    """An aware time in another zone is stored as its UTC instant; the lease columns of the
    supervisor are aware too; a naive datetime is refused (UTC or local time is unknowable)."""
    from app.runs import create_run
    from app.schemas.runs import RunCreate
    from app.settings import Settings

    t = datetime(2026, 3, 1, 14, 30, 0, 123456, tzinfo=timezone(timedelta(hours=2)))
    with migrated.begin() as s:
        run = create_run(s, RunCreate(preset="small", days=1), Settings())
        run.started_at = t
        run.lease_expires_at = t + timedelta(seconds=30)
        run.day_started_at = t
        s.add(EventRow(run_id=run.id, kind="queued", data={}))
    with migrated() as s:
        back = s.get(RunRow, run.id)
        assert back.started_at == t and back.started_at.tzinfo is UTC
        assert back.started_at.hour == 12 and back.started_at.microsecond == 123456
        assert back.lease_expires_at == t + timedelta(seconds=30)
        assert back.day_started_at.tzinfo is UTC
        # comparisons in SQL bind through the same type: a lease expired 10 s before t + 40 s
        expired = select(RunRow.id).where(RunRow.lease_expires_at < t + timedelta(seconds=40))
        assert s.scalars(expired).all() == [run.id]
        assert s.scalar(select(EventRow.created_at)).tzinfo is UTC
    with migrated.begin() as s, pytest.raises(StatementError, match="naive datetime"):
        s.get(RunRow, run.id).finished_at = datetime(2026, 1, 1)
        s.flush()
