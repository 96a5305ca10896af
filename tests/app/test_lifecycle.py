"""The run state machine on a real SQLite file and a real PostgreSQL: the table is the law."""

from __future__ import annotations

import re
import threading
from datetime import timedelta

import pytest
from sqlalchemy import update

from app.db.migrate import upgrade
from app.db.models import EventRow, RunRow, utcnow
from app.db.session import make_engine, make_session_factory
from app.errors import Conflict, NotFound
from app.execution.lifecycle import (
    TRANSITIONS,
    Holder,
    acquire,
    delete,
    expire,
    fail_queued,
    finish,
    interrupt,
    renew,
    request_cancel,
    requeue,
    take_over,
    transition,
)
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings
from app.status import RunStatus


@pytest.fixture
def factory(db_url):
    upgrade(db_url)
    engine = make_engine(db_url, 5_000)
    yield make_session_factory(engine)
    engine.dispose()


def _new_run(factory, status: RunStatus = RunStatus.QUEUED, **values) -> int:
    with factory.begin() as s:
        run_id = create_run(s, RunCreate(preset="small", days=1), Settings()).id
    with factory.begin() as s:
        s.execute(update(RunRow).where(RunRow.id == run_id).values(status=status.value, **values))
    return run_id


def _status(factory, run_id: int) -> str | None:
    with factory() as s:
        run = s.get(RunRow, run_id)
        return None if run is None else run.status


@pytest.mark.parametrize("action", sorted(TRANSITIONS))
def test_each_action_applies_exactly_to_its_sources(factory, action) -> None:
    t = TRANSITIONS[action]
    for status in RunStatus:
        run_id = _new_run(factory, status, claim="c", lease_expires_at=utcnow())
        with factory.begin() as s:
            took = transition(s, run_id, action)
        assert took == (status in t.sources), (action, status)
        want = (t.target.value if t.target else None) if took else status.value
        assert _status(factory, run_id) == want, (action, status)


def test_a_refused_transition_is_a_conflict_and_a_missing_run_not_found(factory) -> None:
    run_id = _new_run(factory, RunStatus.SUCCEEDED)
    with factory.begin() as s, pytest.raises(Conflict, match="is succeeded"):
        transition(s, run_id, "resume", strict=True)
    with factory.begin() as s, pytest.raises(NotFound):
        transition(s, run_id + 1000, "resume", strict=True)
    with factory.begin() as s:
        assert transition(s, run_id, "delete", strict=True)
    with factory.begin() as s, pytest.raises(NotFound):
        transition(s, run_id, "delete", strict=True)


def test_the_claim_and_the_lease_guard_a_transition(factory) -> None:
    live = utcnow() + timedelta(seconds=60)
    run_id = _new_run(factory, RunStatus.RUNNING, claim="mine", lease_expires_at=live)
    with factory.begin() as s:
        assert not transition(s, run_id, "succeed", claim="stale")
        assert not transition(s, run_id, "take_over", claim="mine", expired=True)
    with factory.begin() as s:
        s.execute(
            update(RunRow)
            .where(RunRow.id == run_id)
            .values(lease_expires_at=utcnow() - timedelta(seconds=1))
        )
    with factory.begin() as s:
        assert transition(s, run_id, "take_over", claim="mine", expired=True,
                          values={"claim": "next"})  # fmt: skip
    with factory.begin() as s:
        assert not transition(s, run_id, "succeed", claim="mine")
        assert transition(s, run_id, "succeed", claim="next")
    with factory() as s:
        run = s.get(RunRow, run_id)
        assert (run.status, run.claim, run.lease_expires_at) == ("succeeded", None, None)
        assert run.finished_at is not None and run.finished_at.tzinfo is not None
        kinds = [e.kind for e in s.query(EventRow).filter_by(run_id=run_id)]
        assert kinds[-1] == "run_finished"


def test_cancel_stops_a_queued_run_and_flags_a_running_one(factory) -> None:
    queued, running, done = (
        _new_run(factory, st) for st in (RunStatus.QUEUED, RunStatus.RUNNING, RunStatus.FAILED)
    )
    with factory.begin() as s:
        request_cancel(s, queued)
        request_cancel(s, running)
    with factory.begin() as s, pytest.raises(Conflict, match="is failed"):
        request_cancel(s, done)
    with factory() as s:
        assert s.get(RunRow, queued).status == "cancelled"
        run = s.get(RunRow, running)
        assert (run.status, run.cancel_requested) == ("running", True)


@pytest.mark.parametrize("action", ["delete", "resume", "claim"])
def test_racing_actors_one_wins(factory, action) -> None:
    """Eight threads, eight sessions, one transition each on one run: exactly one wins, the
    others change nothing (compare-and-set in the database, not in Python)."""
    source = next(iter(TRANSITIONS[action].sources))
    run_id = _new_run(factory, source)
    wins: list[bool] = []
    gate = threading.Barrier(8)

    def act() -> None:
        gate.wait()
        with factory.begin() as s:
            wins.append(transition(s, run_id, action, values={} if action == "delete" else None))

    threads = [threading.Thread(target=act) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(wins) == [False] * 7 + [True]


def test_the_database_refuses_a_status_that_is_not_declared(factory) -> None:
    from sqlalchemy.exc import IntegrityError

    run_id = _new_run(factory)
    with pytest.raises(IntegrityError), factory.begin() as s:
        s.execute(update(RunRow).where(RunRow.id == run_id).values(status="paused"))
    assert _status(factory, run_id) == "queued"  # nothing stored was lost


def test_docs_name_every_status_and_every_transition_as_declared() -> None:
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "service.md").read_text()
    listed = doc.split("Statuses: ", 1)[1].split("(stopped)", 1)[0]
    assert [s.value for s in RunStatus] == re.findall(r"`(\w+)`", listed)
    for action, t in TRANSITIONS.items():
        sources = ", ".join(f"`{s.value}`" for s in RunStatus if s in t.sources)
        target = "(deleted)" if t.target is None else f"`{t.target.value}`"
        assert f"| `{action}` | {sources} | {target} | {t.by} |" in doc, action


def _events(factory, run_id: int) -> list[tuple[str, dict]]:
    with factory() as s:
        rows = s.query(EventRow).filter_by(run_id=run_id).order_by(EventRow.id)
        return [(e.kind, e.data) for e in rows]


def test_a_new_run_enters_the_machine_queued_with_its_event(factory) -> None:
    run_id = _new_run(factory)
    with factory() as s:
        run = s.get(RunRow, run_id)
        assert (run.status, run.generation, run.attempt, run.claim) == ("queued", 0, 0, None)
    assert _events(factory, run_id) == [("queued", {"status": "queued"})]


def test_the_lease_api_acquire_renew_take_over_finish(factory) -> None:
    """Each operation guards itself: a task acquires a queued run as queued, renews and ends
    it only while it holds the lease, and takes over only an expired one."""
    run_id = _new_run(factory)
    me, other = Holder("me", "tcp://w1", 11), Holder("other", "tcp://w2", 22)
    with factory.begin() as s:
        assert not acquire(s, run_id, me, generation=1, attempt=0, lease_s=30)  # not so queued
        assert acquire(s, run_id, me, generation=0, attempt=0, lease_s=30)
        assert not acquire(s, run_id, other, generation=0, attempt=0, lease_s=30)
    with factory() as s:
        run = s.get(RunRow, run_id)
        assert (run.status, run.claim, run.worker, run.worker_pid, run.attempt) == (
            "running", "me", "tcp://w1", 11, 1
        )  # fmt: skip
        assert run.started_at is not None and run.lease_expires_at > utcnow()
    with factory.begin() as s:
        assert renew(s, run_id, "me", 30, days_done=1)
        assert not renew(s, run_id, "other", 30)
        # a live lease: no take-over, no expiry
        assert not take_over(s, run_id, other, expired_claim="me", generation=0, attempt=1,
                             lease_s=30)  # fmt: skip
        assert not expire(s, run_id, "me", "interrupt", error="lost")
        s.execute(update(RunRow).where(RunRow.id == run_id)
                  .values(lease_expires_at=utcnow() - timedelta(seconds=1)))  # fmt: skip
    with factory.begin() as s:  # seen at another attempt, then as it is
        assert not take_over(s, run_id, other, expired_claim="me", generation=0, attempt=0,
                             lease_s=30)  # fmt: skip
        assert take_over(s, run_id, other, expired_claim="me", generation=0, attempt=1,
                         lease_s=30)  # fmt: skip
        assert not finish(s, run_id, "me", "succeed")  # no longer the holder
        assert finish(s, run_id, "other", "fail", error="boom; POST .../resume", reported="boom")
    with factory() as s:
        run = s.get(RunRow, run_id)
        assert (run.status, run.claim, run.attempt, run.days_done) == ("failed", None, 2, 1)
        assert run.error == "boom; POST .../resume" and run.lease_expires_at is None
    assert _events(factory, run_id)[-1] == (
        "run_finished", {"status": "failed", "action": "fail", "error": "boom"}
    )  # fmt: skip


def test_expire_fail_queued_interrupt_requeue_and_delete(factory) -> None:
    lost = _new_run(factory, RunStatus.RUNNING, claim="dead", attempt=3,
                    lease_expires_at=utcnow() - timedelta(seconds=1))  # fmt: skip
    with factory.begin() as s:
        assert not expire(s, lost, "dead", "fail", error="lost", generation=0, attempt=2)
        assert expire(s, lost, "dead", "fail", error="lost 3 times", generation=0, attempt=3)
    assert _status(factory, lost) == "failed"
    queued = _new_run(factory)
    with factory.begin() as s:
        assert not fail_queued(s, queued, generation=0, attempt=1, error="x")
        assert fail_queued(s, queued, generation=0, attempt=0, error="its task failed")
    with factory.begin() as s:
        requeue(s, queued, "resume", last_day=1)
    with factory() as s:
        run = s.get(RunRow, queued)
        assert (run.status, run.generation, run.attempt, run.error) == ("queued", 1, 0, None)
    with factory.begin() as s, pytest.raises(Conflict):
        requeue(s, lost, "extend", last_day=99)  # read before another extension committed
    with factory.begin() as s:
        requeue(s, lost, "extend", last_day=1, changes={"last_day": 3})
    with factory() as s:
        run = s.get(RunRow, lost)
        assert (run.status, run.last_day, run.generation, run.attempt) == ("queued", 3, 1, 0)
    with factory.begin() as s:
        assert interrupt(s, queued, "the server stopped")
        assert not interrupt(s, queued, "again")
    with factory.begin() as s:
        delete(s, queued)
    assert _status(factory, queued) is None
    with factory.begin() as s, pytest.raises(NotFound):
        delete(s, queued)
