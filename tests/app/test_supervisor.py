"""The supervisor's tick against a real SQLite file and a recording fake of the Dask client:
what it submits (and under which key, priority and worker config), what it requeues, fails
and interrupts, and what it leaves alone."""

from __future__ import annotations

import threading
from datetime import datetime, timedelta
from typing import Any

import pytest
from sqlalchemy import select, update

from app.db.migrate import upgrade
from app.db.models import EventRow, RunRow, utcnow
from app.db.session import make_engine, make_session_factory
from app.execution.runner import WorkerConfig, execute_run
from app.execution.supervisor import Supervisor, task_key
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings


class FakeFuture:
    """A submitted task: pending until the test ends it."""

    def __init__(self, key: str) -> None:
        self.key = key
        self.status = "pending"
        self._exception: BaseException | None = None

    def done(self) -> bool:
        return self.status != "pending"

    def exception(self) -> BaseException | None:
        return self._exception

    def fail(self, exc: BaseException) -> None:
        self.status, self._exception = "error", exc

    def finish(self) -> None:
        self.status = "finished"


class RecordingClient:
    """The part of distributed.Client the supervisor uses, recording every call."""

    def __init__(self) -> None:
        self.status = "running"
        self.submitted: list[dict[str, Any]] = []
        self.cancelled: list[Any] = []
        self.restarted: list[list[str]] = []
        self.futures: dict[str, FakeFuture] = {}
        self.restart_called = threading.Event()

    def submit(self, fn: Any, *args: Any, key: str, pure: bool, priority: int) -> FakeFuture:
        self.submitted.append({"fn": fn, "args": args, "key": key, "pure": pure,
                               "priority": priority})  # fmt: skip
        future = self.futures[key] = FakeFuture(key)
        return future

    def cancel(self, futures: Any) -> None:
        self.cancelled.append(futures)

    def restart_workers(self, workers: list[str], **kwargs: Any) -> None:
        self.restarted.append(list(workers))
        self.restart_called.set()

    def keys(self) -> list[str]:
        return [s["key"] for s in self.submitted]


SETTINGS = Settings(lease_s=5.0, run_attempts=3, day_timeout_s=60.0, sqlite_busy_timeout_ms=2000)


@pytest.fixture
def db(tmp_path):
    url = f"sqlite:///{tmp_path / 'h.db'}"
    upgrade(url)
    engine = make_engine(url, 5_000)
    yield url, make_session_factory(engine)
    engine.dispose()


def _supervisor(db, client: RecordingClient, **kw: Any) -> Supervisor:
    url, factory = db
    return Supervisor(client, factory, WorkerConfig.of(SETTINGS, url), SETTINGS, **kw)


def _run(factory, days: int = 2, **values: Any) -> int:
    with factory.begin() as s:
        run_id = create_run(s, RunCreate(preset="small", days=days), Settings()).id
    if values:
        with factory.begin() as s:
            s.execute(update(RunRow).where(RunRow.id == run_id).values(**values))
    return run_id


def _row(factory, run_id: int) -> RunRow:
    with factory() as s:
        row = s.get(RunRow, run_id)
        assert row is not None
        return row


def _ago(seconds: float) -> datetime:
    return utcnow() - timedelta(seconds=seconds)


def _in(seconds: float) -> datetime:
    return utcnow() + timedelta(seconds=seconds)


def test_a_tick_submits_each_queued_run_once_with_its_worker_config(db) -> None:
    url, factory = db
    a, b = _run(factory), _run(factory, generation=2, attempt=1)
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.tick()
    assert client.keys() == [task_key(a, 0, 0), task_key(b, 2, 1)]
    first = client.submitted[0]
    assert first["fn"] is execute_run and first["pure"] is False and first["priority"] == 0
    assert first["args"] == (a, WorkerConfig(url, lease_s=5.0, busy_timeout_ms=2000,
                                             attempts=3), 0, 0)  # fmt: skip
    assert client.submitted[1]["args"][2:] == (2, 1)  # generation and attempt: its columns
    sup.tick()  # the same state: nothing submitted again
    assert len(client.submitted) == 2 and sup.submitted == {a, b}
    assert client.cancelled == [] and client.restarted == []
    assert _row(factory, a).status == "queued"  # the tick changes no row of a queued run


def test_the_task_as_submitted_executes_its_run(db) -> None:
    """What the tick hands to Dask is a complete task: called as submitted, it runs."""
    _, factory = db
    run_id = _run(factory, days=1)
    client = RecordingClient()
    _supervisor(db, client).tick()
    (task,) = client.submitted
    assert task["fn"](*task["args"]) == "succeeded"
    assert _row(factory, run_id).status == "succeeded"


def test_a_tick_resubmits_an_expired_lease_first_and_leaves_a_live_one(db) -> None:
    _, factory = db
    lost = _run(factory, status="running", claim="dead", attempt=1, worker="tcp://w1",
                lease_expires_at=_ago(1), day_started_at=_ago(2))  # fmt: skip
    live = _run(factory, status="running", claim="alive", attempt=1, worker="tcp://w2",
                lease_expires_at=_in(60), day_started_at=_ago(2))  # fmt: skip
    client = RecordingClient()
    _supervisor(db, client).tick()
    assert [(s["key"], s["priority"]) for s in client.submitted] == [(task_key(lost, 0, 1), 1)]
    # the take-over itself is the task's (it finds the lease expired): the rows are as seen
    assert (_row(factory, lost).status, _row(factory, lost).claim) == ("running", "dead")
    assert (_row(factory, live).status, _row(factory, live).claim) == ("running", "alive")


def test_without_a_scheduler_an_expired_lease_is_interrupted(db) -> None:
    _, factory = db
    lost = _run(factory, status="running", claim="dead", attempt=1, lease_expires_at=_ago(1))
    client = RecordingClient()
    client.status = "closed"  # the embedded cluster's client, gone: nothing to reconnect to
    _supervisor(db, client).tick()
    assert client.submitted == []
    row = _row(factory, lost)
    assert row.status == "interrupted" and row.claim is None and row.lease_expires_at is None
    assert "scheduler was unreachable" in row.error and "resume" in row.error


def test_a_day_past_the_timeout_fails_and_its_worker_is_restarted(db) -> None:
    _, factory = db
    hung = _run(factory, status="running", claim="c", attempt=1, worker="tcp://w1",
                lease_expires_at=_in(60), day_started_at=_ago(61))  # fmt: skip
    client = RecordingClient()
    _supervisor(db, client).tick()
    row = _row(factory, hung)
    assert row.status == "failed" and "did not finish within 60 s" in row.error
    assert client.restart_called.wait(10) and client.restarted == [["tcp://w1"]]
    with factory() as s:
        event = s.scalars(select(EventRow).where(EventRow.run_id == hung)
                          .order_by(EventRow.id.desc())).first()  # fmt: skip
    assert event is not None and event.kind == "run_finished"
    assert event.data["error"].endswith("its worker tcp://w1 was restarted")
    assert client.submitted == []


def test_a_task_that_could_not_start_fails_its_run_unless_queued_again(db) -> None:
    _, factory = db
    a, b = _run(factory), _run(factory)
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.tick()
    # b is queued again meanwhile (a new generation), then both tasks fail to start
    with factory.begin() as s:
        s.execute(update(RunRow).where(RunRow.id == b).values(generation=1))
    for key in (task_key(a, 0, 0), task_key(b, 0, 0)):
        client.futures[key].fail(RuntimeError("no module named hierctl"))
    sup.tick()
    row = _row(factory, a)
    assert row.status == "failed" and "its task failed: no module named hierctl" in row.error
    assert _row(factory, b).status == "queued"  # its generation moved on: left to its task
    assert client.keys()[-1] == task_key(b, 1, 0)  # ... which this tick submitted


def test_a_finished_task_is_forgotten_and_a_supervisor_keeps_to_its_runs(db) -> None:
    _, factory = db
    mine, other = _run(factory), _run(factory)
    client = RecordingClient()
    sup = _supervisor(db, client, runs=frozenset({mine}))
    sup.tick()
    assert client.keys() == [task_key(mine, 0, 0)]
    client.futures[task_key(mine, 0, 0)].finish()
    sup.tick()  # forgotten, and the run still queued as it was: submitted again (Dask
    # would find the key done; the task itself then finds nothing to do)
    assert client.keys() == [task_key(mine, 0, 0)] * 2
    assert _row(factory, other).status == "queued"


def test_the_shutdown_interrupts_what_this_supervisor_submitted(db) -> None:
    _, factory = db
    a, b = _run(factory), _run(factory)
    client = RecordingClient()
    sup = _supervisor(db, client, runs=frozenset({a}))
    sup.tick()
    assert sup.interrupt_submitted() == [a]
    assert _row(factory, a).status == "interrupted" and _row(factory, b).status == "queued"
    assert sup.interrupt_submitted() == []  # already stopped
