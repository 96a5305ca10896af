"""The run task on its own (no Dask): lease, take-over, stop, a locked database."""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from datetime import timedelta

import pytest
from sqlalchemy import func, select, update

from app.db import identity
from app.db.migrate import upgrade
from app.db.models import DayRow, RunRow, utcnow
from app.db.session import make_engine, make_session_factory
from app.execution import faults
from app.execution.runner import WorkerConfig, execute_run
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings
from tests.db_backends import backend_of


@pytest.fixture
def db(db_url):
    upgrade(db_url)
    engine = make_engine(db_url, 5_000)
    yield db_url, make_session_factory(engine)
    engine.dispose()


def _queue(factory, days: int, **values) -> int:
    with factory.begin() as s:
        run_id = create_run(s, RunCreate(preset="small", days=days, seed=2), Settings()).id
    if values:
        with factory.begin() as s:
            s.execute(update(RunRow).where(RunRow.id == run_id).values(**values))
    return run_id


def _run(factory, run_id: int) -> RunRow:
    with factory() as s:
        return s.get(RunRow, run_id)


def _days(factory, run_id: int) -> list[int]:
    with factory() as s:
        return list(
            s.scalars(select(DayRow.day).where(DayRow.run_id == run_id).order_by(DayRow.day))
        )


def test_a_queued_run_executes_and_releases_its_lease(db) -> None:
    url, factory = db
    run_id = _queue(factory, 2)
    assert execute_run(run_id, WorkerConfig(url), generation=0, attempt=0) == "succeeded"
    run = _run(factory, run_id)
    assert (run.status, run.days_done, run.attempt) == ("succeeded", 2, 1)
    assert run.claim is None and run.lease_expires_at is None
    assert _days(factory, run_id) == [1, 2]
    # the same task again (Dask may re-run one): nothing to do, nothing written twice
    assert execute_run(run_id, WorkerConfig(url), generation=0, attempt=0) == "skipped"
    assert _days(factory, run_id) == [1, 2]


def test_the_task_uses_its_worker_config_as_given(db, tmp_path, monkeypatch) -> None:
    """The database of the task's WorkerConfig, whatever the worker's environment says
    (once HIERCTL_DATABASE_URL overrode the URL the server handed over)."""
    url, factory = db
    monkeypatch.setenv("HIERCTL_DATABASE_URL", f"sqlite:///{tmp_path / 'elsewhere.db'}")
    run_id = _queue(factory, 1)
    assert execute_run(run_id, WorkerConfig(url), generation=0, attempt=0) == "succeeded"
    assert _run(factory, run_id).status == "succeeded"
    assert not (tmp_path / "elsewhere.db").exists()


def test_a_task_whose_url_reaches_another_database_refuses_it(db, tmp_path) -> None:
    """The server's database id travels with the task: a URL that reaches another database
    from the worker (here: another file, migrated, holding a run of the same id) is refused
    before anything is claimed or written, in either database."""
    url, factory = db
    run_id = _queue(factory, 1)
    server_id = identity.read_id(factory.kw["bind"])
    assert server_id is not None and len(server_id) == 32
    other = f"sqlite:///{tmp_path / 'other.db'}"
    upgrade(other)
    other_engine = make_engine(other)
    other_factory = make_session_factory(other_engine)
    other_run = _queue(other_factory, 1)
    assert other_run == run_id and identity.read_id(other_engine) != server_id
    config = WorkerConfig(other, database_id=server_id)
    with pytest.raises(identity.WrongDatabase, match="not the server's"):
        execute_run(run_id, config, generation=0, attempt=0)
    for f in (factory, other_factory):
        run = _run(f, run_id)
        assert (run.status, run.claim, run.days_done) == ("queued", None, 0)
    other_engine.dispose()
    # the right database with its id: the task runs
    assert execute_run(run_id, WorkerConfig(url, database_id=server_id), 0, 0) == "succeeded"


def test_a_run_whose_lease_expired_is_taken_over(db) -> None:
    """Its worker died mid-day: the run is `running` under a lease nobody renews. Dask's
    re-run of the task (same generation and attempt) waits for the lease to expire and
    takes the run over."""
    url, factory = db
    soon = utcnow() + timedelta(seconds=1.5)
    run_id = _queue(factory, 2, status="running", claim="dead", attempt=1, lease_expires_at=soon)
    t0 = time.monotonic()
    assert (
        execute_run(run_id, WorkerConfig(url, lease_s=3.0), generation=0, attempt=0) == "succeeded"
    )
    assert time.monotonic() - t0 > 1.0  # it waited for the lease
    run = _run(factory, run_id)
    assert (run.status, run.attempt, run.days_done) == ("succeeded", 2, 2)


def test_a_run_held_by_a_live_worker_is_left_to_it(db) -> None:
    url, factory = db
    run_id = _queue(factory, 2, status="running", claim="alive", attempt=1,
                    lease_expires_at=utcnow() + timedelta(seconds=1))  # fmt: skip
    done = threading.Event()

    def renew() -> None:  # the live worker's lease thread
        while not done.wait(0.3):
            with factory.begin() as s:
                s.execute(
                    update(RunRow)
                    .where(RunRow.id == run_id)
                    .values(lease_expires_at=utcnow() + timedelta(seconds=1))
                )

    holder = threading.Thread(target=renew)
    holder.start()
    try:
        assert (
            execute_run(run_id, WorkerConfig(url, lease_s=1.0), generation=0, attempt=0)
            == "skipped"
        )
    finally:
        done.set()
        holder.join()
    run = _run(factory, run_id)
    assert (run.status, run.claim, run.days_done) == ("running", "alive", 0)


def test_a_run_that_loses_its_worker_too_often_fails(db) -> None:
    url, factory = db
    run_id = _queue(factory, 2, status="running", claim="dead", attempt=3,
                    lease_expires_at=utcnow() - timedelta(seconds=1))  # fmt: skip
    assert execute_run(run_id, WorkerConfig(url, attempts=3), generation=0, attempt=2) == "skipped"
    run = _run(factory, run_id)
    assert run.status == "failed" and "lost 3 times" in run.error and "resume" in run.error


def test_a_task_of_an_older_queueing_does_nothing(db) -> None:
    url, factory = db
    run_id = _queue(factory, 1, generation=2)
    assert execute_run(run_id, WorkerConfig(url), generation=1, attempt=0) == "skipped"
    assert _run(factory, run_id).status == "queued"


def _steal_after_day_one(factory, run_id: int) -> int:
    """Once the run's first day is stored, hand its lease to another claim; the days stored
    by then."""
    t0 = time.monotonic()
    while _run(factory, run_id).days_done < 1:
        assert time.monotonic() - t0 < 120
        time.sleep(0.05)
    with factory.begin() as s:
        s.execute(update(RunRow).where(RunRow.id == run_id).values(claim="thief"))
        return int(
            s.scalar(select(func.count()).select_from(DayRow).where(DayRow.run_id == run_id))
        )


def test_a_task_whose_lease_is_taken_stops_without_writing(db) -> None:
    """The lease passed to another task (this worker was taken for lost): the old task's
    next write finds another claim and stops; it never writes a day for the new holder."""
    url, factory = db
    run_id = _queue(factory, 200)
    result: list[str] = []
    task = threading.Thread(
        target=lambda: result.append(execute_run(run_id, WorkerConfig(url), 0, 0))
    )
    task.start()
    n_days = _steal_after_day_one(factory, run_id)
    task.join(timeout=120)
    assert result == ["stopped"]
    assert len(_days(factory, run_id)) <= n_days  # nothing after the theft
    assert _run(factory, run_id).claim == "thief"


def test_a_paused_task_whose_lease_is_taken_stops_at_once(db, tmp_path, monkeypatch) -> None:
    """A test's pause between days (app/execution/faults.py) ends with what ends the run: the run
    held under another claim ends it at the next look, not at the lease's next renewal (a third
    of lease_s, here 200 s)."""
    url, factory = db
    go = tmp_path / "go"  # the pause's own way out, should this test fail
    monkeypatch.setenv(faults.VARIABLE, f"pause@day=1@seed=2@until={go}")
    run_id = _queue(factory, 3)
    result: list[str] = []
    task = threading.Thread(
        target=lambda: result.append(execute_run(run_id, WorkerConfig(url, lease_s=600.0), 0, 0)),
        daemon=True,
    )
    task.start()
    try:
        _steal_after_day_one(factory, run_id)
        task.join(timeout=30)
        assert result == ["stopped"]
        assert _days(factory, run_id) == [1] and _run(factory, run_id).claim == "thief"
    finally:
        go.touch()
        task.join(timeout=120)


def test_cancel_is_honoured_at_the_next_day(db) -> None:
    url, factory = db
    run_id = _queue(factory, 200)
    result: list[str] = []
    task = threading.Thread(
        target=lambda: result.append(execute_run(run_id, WorkerConfig(url), 0, 0))
    )
    task.start()
    while _run(factory, run_id).days_done < 1:
        time.sleep(0.05)
    with factory.begin() as s:
        s.execute(update(RunRow).where(RunRow.id == run_id).values(cancel_requested=True))
    task.join(timeout=120)
    run = _run(factory, run_id)
    assert result == ["cancelled"] and run.status == "cancelled" and run.days_done < 200
    assert _days(factory, run_id) == list(range(1, run.days_done + 1))


def test_a_locked_database_delays_the_days_and_loses_nothing(db, caplog) -> None:
    """Another process holds SQLite's write lock for seconds, past the busy timeout: the
    task keeps the day in memory, writes it once the lock is free, and finishes."""
    url, factory = db
    if backend_of(url) != "sqlite":
        pytest.skip("SQLite's file lock")
    caplog.set_level(logging.WARNING, logger="hierctl.runner")
    run_id = _queue(factory, 8)
    result: list[str] = []
    task = threading.Thread(
        target=lambda: result.append(
            execute_run(run_id, WorkerConfig(url, busy_timeout_ms=100), 0, 0)
        )
    )
    task.start()
    while _run(factory, run_id).days_done < 1:
        time.sleep(0.05)
    lock = sqlite3.connect(url.removeprefix("sqlite:///"), isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")
    try:
        t0 = time.monotonic()
        while "database unavailable" not in caplog.text:
            assert time.monotonic() - t0 < 60, "the task never hit the lock"
            time.sleep(0.05)
        held = _run(factory, run_id).days_done  # reads go on (WAL)
        time.sleep(1.0)
        assert _run(factory, run_id).days_done == held
    finally:
        lock.rollback()
        lock.close()
    task.join(timeout=120)
    assert result == ["succeeded"]
    assert _days(factory, run_id) == list(range(1, 9))


def test_a_claim_waits_for_a_locked_database(db) -> None:
    url, factory = db
    if backend_of(url) != "sqlite":
        pytest.skip("SQLite's file lock")
    run_id = _queue(factory, 1)
    lock = sqlite3.connect(url.removeprefix("sqlite:///"), isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")
    result: list[str] = []
    task = threading.Thread(
        target=lambda: result.append(
            execute_run(run_id, WorkerConfig(url, busy_timeout_ms=100), 0, 0)
        )
    )
    try:
        task.start()
        time.sleep(1.5)
        assert _run(factory, run_id).status == "queued" and not result
    finally:
        lock.rollback()
        lock.close()
    task.join(timeout=120)
    assert result == ["succeeded"]


def test_a_continuation_of_a_continuation_inherits_every_observation_once(db) -> None:
    """``continue_from`` copies the source's observations (its own and those it inherited,
    in their order) marked ``inherited`` with the run each one was made in."""
    from app.db.models import EdgeObservationRow as Obs

    url, factory = db
    a = _queue(factory, 1)
    assert execute_run(a, WorkerConfig(url), generation=0, attempt=0) == "succeeded"
    ids = [a]
    for _ in range(2):
        with factory.begin() as s:
            body = RunCreate(continue_from=ids[-1], days=1)
            ids.append(create_run(s, body, Settings()).id)
        assert execute_run(ids[-1], WorkerConfig(url), generation=0, attempt=0) == "succeeded"

    def rows(run_id: int) -> list[tuple]:
        with factory() as s:
            return [
                (o.day, o.vehicle, o.from_node, o.to_node, o.time, o.energy, o.inherited,
                 o.source_run_id)
                for o in s.scalars(select(Obs).where(Obs.run_id == run_id).order_by(Obs.id))
            ]  # fmt: skip

    own = {r: [x for x in rows(r) if not x[6]] for r in ids}
    assert all(own.values())
    c = rows(ids[2])
    made_in = [ids[0]] * len(own[ids[0]]) + [ids[1]] * len(own[ids[1]])
    assert [x[:6] for x in c if x[6]] == [x[:6] for x in own[ids[0]] + own[ids[1]]]
    assert [x[7] for x in c if x[6]] == made_in
    assert [x for x in c if not x[6]] == own[ids[2]] and own[ids[2]][0][0] == 3
