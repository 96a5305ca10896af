"""The run executor on its own: a real SQLite file, a real spawn pool, a real lock."""

from __future__ import annotations

import logging
import sqlite3
import time
from pathlib import Path

from app import executor as executor_module
from app.db.migrate import upgrade
from app.db.models import RunRow
from app.db.session import make_engine, make_session_factory
from app.executor import RunExecutor
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings


def test_a_run_that_cannot_be_claimed_fails_after_the_attempts_and_keeps_its_row(
    tmp_path, monkeypatch, caplog
) -> None:
    """The database stays locked past CLAIM_ATTEMPTS claims: the run becomes `failed` with
    the reason (resumable), instead of retrying forever, once the watchdog can write."""
    monkeypatch.setattr(executor_module, "CLAIM_ATTEMPTS", 3)
    db_path = tmp_path / "hierctl.db"
    url = f"sqlite:///{db_path}"
    upgrade(url)
    engine = make_engine(url, 100)
    factory = make_session_factory(engine)
    with factory.begin() as s:
        run_id = create_run(s, RunCreate(preset="small", days=1), Settings()).id
    lock = sqlite3.connect(db_path, isolation_level=None)
    lock.execute("BEGIN IMMEDIATE")
    caplog.set_level(logging.WARNING, logger="hierctl.executor")
    ex = RunExecutor(url, workers=1, busy_timeout_ms=100, watch_s=0.05)
    try:
        ex.submit(run_id)
        # two claims fail and are retried; the third fails too, and marking the run failed
        # cannot be written either while the lock is held
        t0 = time.monotonic()
        while not (
            caplog.text.count(f"run {run_id}: its claim failed") == 2
            and "run watchdog: database unavailable" in caplog.text
        ):
            assert time.monotonic() - t0 < 60, caplog.text
            time.sleep(0.05)
        with factory() as s:
            assert s.get(RunRow, run_id).status == "queued"  # nothing could be written
        lock.rollback()
        t0 = time.monotonic()
        while True:
            with factory() as s:
                run = s.get(RunRow, run_id)
                if run.status != "queued":
                    break
            assert time.monotonic() - t0 < 30, "the run was never settled"
            time.sleep(0.05)
        assert run.status == "failed", run.error
        assert "could not be claimed in 3 attempts" in run.error
        assert "database is locked" in run.error
    finally:
        lock.close()
        ex.shutdown()
        engine.dispose()


def test_settling_an_unrecorded_run_is_guarded_by_the_claim_and_keeps_a_cancel(tmp_path) -> None:
    from app.runs import settle_unrecorded

    url = f"sqlite:///{tmp_path / 'hierctl.db'}"
    upgrade(url)
    engine = make_engine(url, 1000)
    factory = make_session_factory(engine)
    try:
        with factory.begin() as s:
            ids = [create_run(s, RunCreate(preset="small", days=1), Settings()).id for _ in "ab"]
        with factory.begin() as s:
            for rid, cancel in zip(ids, (False, True), strict=True):
                run = s.get(RunRow, rid)
                run.status, run.claim, run.cancel_requested = "running", f"c{rid}", cancel
        with factory.begin() as s:
            # another claim (the run was resumed and claimed again): left alone
            assert settle_unrecorded(s, ids[0], "stale", "database is locked") is None
            assert settle_unrecorded(s, ids[0], f"c{ids[0]}", "database is locked") == (
                "interrupted"
            )
            assert settle_unrecorded(s, ids[1], f"c{ids[1]}", "database is locked") == "cancelled"
        with factory() as s:
            a, b = (s.get(RunRow, rid) for rid in ids)
            assert (a.status, a.claim) == ("interrupted", None)
            assert "database is locked" in a.error and "resume" in a.error
            assert (b.status, b.cancel_requested) == ("cancelled", False)
    finally:
        engine.dispose()


def test_a_pool_whose_idle_worker_hangs_is_replaced_and_the_run_executes(tmp_path) -> None:
    """A worker stopped (SIGSTOP: hung) while idle keeps the pool's queue lock: no task is
    picked up again. The watchdog sees a run handed over long ago, still queued, and none
    running, and replaces the pool; the run then executes."""
    import multiprocessing as mp
    import os
    import signal

    url = f"sqlite:///{tmp_path / 'hierctl.db'}"
    upgrade(url)
    engine = make_engine(url, 1000)
    factory = make_session_factory(engine)
    ex = RunExecutor(url, workers=1, watch_s=0.2, stuck_s=3.0)
    try:
        ex.start()
        (worker,) = mp.active_children()
        time.sleep(5.0)  # spawned, engine imported, waiting for a task: holds the lock
        os.kill(worker.pid, signal.SIGSTOP)
        with factory.begin() as s:
            run_id = create_run(s, RunCreate(preset="small", days=1), Settings()).id
        ex.submit(run_id)
        t0 = time.monotonic()
        while True:
            with factory() as s:
                status = s.get(RunRow, run_id).status
            if status not in ("queued", "running"):
                break
            assert time.monotonic() - t0 < 90, f"run still {status}"
            time.sleep(0.2)
        assert status == "succeeded"
        assert not worker.is_alive()  # the hung worker was killed with its pool
    finally:
        ex.shutdown()
        engine.dispose()


def test_a_run_whose_worker_hangs_mid_day_fails_and_the_pool_runs_the_next(
    tmp_path, caplog
) -> None:
    """A worker stopped (SIGSTOP: hung) while it executes a run never stores its day nor
    reaches the cancel check. After the day timeout its worker is killed even while the
    database is locked (a worker hung inside its day's transaction holds the lock itself);
    the run is failed with the reason (resumable) once the database is free, and the next
    run executes on the worker that replaces it, without the pool being taken for stuck (the
    next run waited behind the hung one longer than ``stuck_s``)."""
    import os
    import signal

    db_path = tmp_path / "hierctl.db"
    url = f"sqlite:///{db_path}"
    upgrade(url)
    engine = make_engine(url, 1000)
    factory = make_session_factory(engine)
    caplog.set_level(logging.WARNING, logger="hierctl.executor")
    ex = RunExecutor(
        url, workers=1, busy_timeout_ms=200, watch_s=0.2, stuck_s=8.0, day_timeout_s=10.0
    )

    def wait_for(run_id: int, done: tuple[str, ...], limit_s: float) -> RunRow:
        t0 = time.monotonic()
        while True:
            with factory() as s:
                run = s.get(RunRow, run_id)
                if run.status in done:
                    return run
            assert time.monotonic() - t0 < limit_s, f"run {run_id} still {run.status}"
            time.sleep(0.1)

    def gone(pid: int) -> bool:  # killed: no process, or a zombie until the pool reaps it
        stat = Path(f"/proc/{pid}/stat")
        return not stat.exists() or stat.read_text().split()[2] in ("Z", "X")

    lock = sqlite3.connect(db_path, isolation_level=None, timeout=60)
    try:
        with factory.begin() as s:
            hung, after = (
                create_run(s, RunCreate(preset="small", days=days, seed=1), Settings()).id
                for days in (10, 1)
            )
        ex.submit(hung)
        pid = wait_for(hung, ("running",), 60).worker_pid
        os.kill(pid, signal.SIGSTOP)
        ex.submit(after)
        # the lock: at once, or once the watchdog has killed a worker stopped holding it
        lock.execute("BEGIN IMMEDIATE")
        t0 = time.monotonic()
        while not gone(pid):
            assert time.monotonic() - t0 < 60, "the hung worker was not killed"
            time.sleep(0.1)
        time.sleep(1.0)  # a few ticks: the status cannot be written while the lock is held
        with factory() as s:
            assert s.get(RunRow, hung).status == "running"
        lock.rollback()
        run = wait_for(hung, ("failed", "succeeded", "interrupted"), 30)
        assert run.status == "failed", run.error
        assert "did not finish within 10 s" in run.error and "resume" in run.error
        assert run.days_done < 10 and run.claim is None
        assert wait_for(after, ("succeeded", "failed"), 90).status == "succeeded"
        assert "did not finish within 10 s" in caplog.text
        assert "the pool is stuck" not in caplog.text
    finally:
        lock.close()
        ex.shutdown()
        engine.dispose()
