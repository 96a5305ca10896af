"""The supervisor's tick against a real SQLite file and a recording fake of the Dask client:
what it submits (and under which key, priority and worker config), what it requeues, fails
and interrupts, and what it leaves alone."""

from __future__ import annotations

import threading
from datetime import datetime, timedelta
from types import SimpleNamespace
from typing import Any

import pytest
from sqlalchemy import select, update

from app.db.migrate import upgrade
from app.db.models import EventRow, RunRow, utcnow
from app.db.session import make_engine, make_session_factory
from app.execution import lifecycle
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
        self.scheduler_id = "Scheduler-1"
        self.plugins: list[str] = []
        # what the scheduler and its workers hold, in distributed's own attribute names
        # (Scheduler.tasks: TaskState.state, .processing_on; Worker.state.tasks)
        self.tasks: dict[str, SimpleNamespace] = {}
        self.worker_tasks: dict[str, dict[str, SimpleNamespace]] = {}

    def submit(self, fn: Any, *args: Any, key: str, pure: bool, priority: int) -> FakeFuture:
        self.submitted.append({"fn": fn, "args": args, "key": key, "pure": pure,
                               "priority": priority})  # fmt: skip
        future = self.futures[key] = FakeFuture(key)
        return future

    def cancel(self, futures: Any, force: bool = False) -> None:
        self.cancelled.append(futures)
        for f in futures:
            f.status = "cancelled"

    def scheduler_info(self, n_workers: int = -1) -> dict[str, Any]:
        return {"id": self.scheduler_id}

    def register_plugin(self, plugin: Any, name: str) -> None:
        self.plugins.append(name)

    def run_on_scheduler(self, fn: Any, *args: Any) -> Any:
        return fn(*args, dask_scheduler=SimpleNamespace(tasks=self.tasks))

    def run(self, fn: Any, *args: Any, workers: list[str], on_error: str) -> dict[str, Any]:
        return {w: fn(*args, dask_worker=SimpleNamespace(state=SimpleNamespace(
            tasks=self.worker_tasks.get(w, {})))) for w in workers}  # fmt: skip

    def processing(self, key: str, worker: str | None) -> None:
        """The scheduler has ``key`` processing on ``worker``."""
        on = None if worker is None else SimpleNamespace(address=worker)
        self.tasks[key] = SimpleNamespace(state="processing", processing_on=on)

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


def _interrupted(factory, cause: lifecycle.Cause | None, run_id: int | None = None) -> int:
    """A run (``run_id``, or a new one) claimed by a task as queued, then interrupted by that
    task with ``cause`` (None: as recorded before causes were)."""
    run_id = _run(factory) if run_id is None else run_id
    row = _row(factory, run_id)
    with factory.begin() as s:
        holder = lifecycle.Holder("c", "tcp://w1", 1)
        assert lifecycle.acquire(s, run_id, holder, generation=row.generation,
                                 attempt=row.attempt, lease_s=5.0)  # fmt: skip
        assert lifecycle.finish(s, run_id, "c", "interrupt", error="lost", cause=cause)
    return run_id


def _queued_events(factory, run_id: int) -> list[dict]:
    with factory() as s:
        rows = s.scalars(
            select(EventRow)
            .where(EventRow.run_id == run_id, EventRow.kind == "queued")
            .order_by(EventRow.id)
        )
        return [e.data for e in rows]  # fmt: skip


def test_a_run_the_schedulers_loss_interrupted_resumes_once_a_scheduler_answers(db) -> None:
    _, factory = db
    run_id = _interrupted(factory, lifecycle.SCHEDULER_LOST)
    client = RecordingClient()
    client.status = "connecting"  # the scheduler still gone: nothing to resume on
    sup = _supervisor(db, client)
    sup.tick()
    assert _row(factory, run_id).status == "interrupted" and client.submitted == []
    client.status = "running"  # back
    sup.tick()
    row = _row(factory, run_id)
    assert (row.status, row.generation, row.attempt, row.error) == ("queued", 1, 0, None)
    assert client.keys() == [task_key(run_id, 1, 0)]  # at once, as a new generation
    assert client.submitted[0]["priority"] == 1  # before the runs not yet started
    assert _queued_events(factory, run_id)[-1] == {
        "status": "queued", "action": "auto_resume", "cause": "scheduler_lost", "resumes": 1,
    }  # fmt: skip
    sup.tick()
    assert client.keys() == [task_key(run_id, 1, 0)]  # once


def test_automatic_resumes_are_bounded_per_queueing_by_the_api(db) -> None:
    _, factory = db
    run_id = _run(factory)
    sup = _supervisor(db, RecordingClient())
    for n in (1, 2, 3):  # SETTINGS: auto_resumes 3 (the default)
        _interrupted(factory, lifecycle.SCHEDULER_LOST, run_id)
        sup.tick()
        assert _row(factory, run_id).status == "queued", n
        assert _queued_events(factory, run_id)[-1]["resumes"] == n
    _interrupted(factory, lifecycle.SCHEDULER_LOST, run_id)
    sup.tick()
    sup.tick()
    row = _row(factory, run_id)
    assert (row.status, row.error) == ("interrupted", "lost")  # spent: left to the user
    with factory.begin() as s:  # the user resumes it: a new budget
        lifecycle.requeue(s, run_id, "resume", last_day=row.last_day)
    _interrupted(factory, lifecycle.SCHEDULER_LOST, run_id)
    sup.tick()
    assert _row(factory, run_id).status == "queued"
    assert _queued_events(factory, run_id)[-1]["resumes"] == 1


def test_only_the_schedulers_loss_is_resumed_automatically(db) -> None:
    _, factory = db
    closed = _interrupted(factory, lifecycle.WORKER_CLOSED)  # stopped by its operator
    before = _interrupted(factory, None)  # interrupted before causes were recorded
    wanted_stop = _run(factory, status="running", claim="c", attempt=1,
                       lease_expires_at=_in(60), day_started_at=_ago(1))  # fmt: skip
    with factory.begin() as s:  # a user's cancel, then the scheduler went: the cancel wins
        lifecycle.request_cancel(s, wanted_stop)
        lifecycle.finish(s, wanted_stop, "c", "interrupt", cause=lifecycle.SCHEDULER_LOST)
    cancelled = _run(factory)
    with factory.begin() as s:
        lifecycle.request_cancel(s, cancelled)
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.tick()
    shut = _run(factory)
    sup.tick()
    assert sup.interrupt_submitted() == [shut]  # an embedded cluster's shutdown
    sup.tick()
    for run_id, status in ((closed, "interrupted"), (before, "interrupted"),
                           (wanted_stop, "interrupted"), (cancelled, "cancelled"),
                           (shut, "interrupted")):  # fmt: skip
        assert _row(factory, run_id).status == status, run_id
    assert client.keys() == [task_key(shut, 0, 0)]


def test_a_new_scheduler_gets_the_workers_plugins_again(db) -> None:
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.tick()
    assert client.plugins == []  # connect() registered them on this one
    client.scheduler_id = "Scheduler-2"  # restarted: it knows none
    sup.tick()
    sup.tick()
    assert client.plugins == ["hierctl-no-profiler", "hierctl-malloc-thresholds"]


def test_a_task_the_scheduler_lost_is_submitted_again(db) -> None:
    _, factory = db
    forgotten, stuck, waiting, executing = (_run(factory) for _ in range(4))
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.lost_after_s = 0.0  # every tick looks
    sup.tick()
    keys = {r: task_key(r, 0, 0) for r in (forgotten, stuck, waiting, executing)}
    # the scheduler does not know `forgotten`'s key (it was restarted); it gave `stuck` to
    # a worker that does not have it (issue 15), `executing` to one that runs it; `waiting`
    # waits for a free worker
    client.processing(keys[stuck], "tcp://w1")
    client.processing(keys[executing], "tcp://w2")
    client.worker_tasks["tcp://w2"] = {keys[executing]: SimpleNamespace(state="executing")}
    client.tasks[keys[waiting]] = SimpleNamespace(state="queued", processing_on=None)
    sup.tick()
    assert [f.key for (f,) in client.cancelled] == [keys[forgotten], keys[stuck]]
    sup.tick()  # the next tick submits them again, under the same keys
    assert client.keys()[4:] == [keys[forgotten], keys[stuck]]
    assert all(_row(factory, r).status == "queued" for r in keys)


def test_a_run_under_a_live_lease_is_never_taken_for_lost(db) -> None:
    """Whatever the scheduler says of its task: the run's lease, renewed, proves it runs
    (a second task could only wait for that lease)."""
    _, factory = db
    run_id = _run(factory)
    client = RecordingClient()
    sup = _supervisor(db, client)
    sup.lost_after_s = 0.0
    sup.tick()
    with factory.begin() as s:  # its task claimed it and renews the lease
        holder = lifecycle.Holder("c", "tcp://w1", 1)
        assert lifecycle.acquire(s, run_id, holder, generation=0, attempt=0, lease_s=60)
    sup.tick()  # the scheduler knows no task at all
    sup.tick()
    assert client.cancelled == [] and client.keys() == [task_key(run_id, 0, 0)]
    assert _row(factory, run_id).claim == "c"
