"""The run executor: a pool of worker processes, embedded in the API server.

Runs execute outside the request path: a POST only stores the run and hands its id to the
pool; a worker process (:func:`app.runner.execute_run`) does the simulation and writes each
day to the database, where the API reads it. Processes, not threads: the engine is CPU-bound
Python and would starve the event loop of the GIL. ``spawn``: the workers share nothing with
the server (no forked sockets, locks or database connections).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from multiprocessing.pool import AsyncResult, Pool

from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.db.session import db_reason, make_engine, make_session_factory
from app.runner import DatabaseUnavailable, execute_run
from app.runs import (
    fail_stalled,
    fail_unclaimed,
    interrupt_dead_workers,
    run_status,
    run_statuses,
    running_days,
    settle_unrecorded,
)

RETRY_MAX_S = 60.0  # longest wait between two claims of a run whose claim failed
CLAIM_ATTEMPTS = 10  # then the run fails (resumable): 5–10 min of an unavailable database
TERMINATE_TIMEOUT_S = 10.0  # how long shutdown waits for the pool to stop before killing it
STUCK_S = 60.0  # a run handed to an idle pool and not claimed for this long: the pool is stuck
DAY_TIMEOUT_S = 1800.0  # a day of a run still not stored after this long: its worker is hung

log = logging.getLogger("hierctl.executor")


def _exit_on_sigterm(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def _init_worker(nice: int) -> None:
    """Lower the worker's CPU priority (the API threads come first), import the engine once.

    SIGTERM unwinds the worker instead of killing it outright. An idle worker waits for its
    next task holding the pool's shared queue lock; killed there (a SIGTERM to the server's
    whole process group, as `kill -- -PGID` or a service manager sends it), it never releases
    the lock, the replacement worker blocks on it and ``Pool.terminate`` waits for it forever:
    the server hung at shutdown. Unwinding releases the lock in most cases, not all: a worker
    that has just acquired it when the signal lands is stopped before the ``with`` block
    that releases it (2 in 20 tries of a probe). :meth:`RunExecutor.shutdown`'s kill after
    :data:`TERMINATE_TIMEOUT_S` is what guarantees the exit; this keeps it the rare path. A
    run the worker was executing stays ``running`` with a dead pid and is marked interrupted
    like any other lost worker.
    """
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    if nice and hasattr(os, "nice"):
        os.nice(nice)
    import sim.engine  # noqa: F401


class RunExecutor:
    """A ``spawn`` process pool of ``workers`` processes that execute stored runs by id."""

    def __init__(
        self,
        database_url: str,
        workers: int = 2,
        busy_timeout_ms: int = 30_000,
        nice: int = 0,
        watch_s: float = 2.0,
        stuck_s: float = STUCK_S,
        day_timeout_s: float = DAY_TIMEOUT_S,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers: need at least 1, got {workers}")
        self.database_url = database_url
        self.workers = workers
        self.busy_timeout_ms = busy_timeout_ms
        self.nice = nice
        self.watch_s = watch_s
        self.stuck_s = stuck_s
        self.day_timeout_s = day_timeout_s  # 0: no limit
        self._stop = threading.Event()
        self._watcher: threading.Thread | None = None
        self._pool: Pool | None = None
        self._submitted: set[int] = set()
        self._tasks: dict[int, AsyncResult] = {}  # the latest task of each run, until settled
        self._retries: dict[int, tuple[int, float]] = {}  # run: (claims failed, next try at)
        self._dispatched_at: dict[int, float] = {}  # run: when its latest task was handed over
        self._day_seen: dict[int, tuple[str, int, float]] = {}  # run: (claim, day, first seen)
        self._stalled: dict[int, tuple[str, str]] = {}  # killed, status not yet written
        self._lock = threading.Lock()
        self._closed = False

    def _new_pool(self) -> Pool:
        return mp.get_context("spawn").Pool(
            self.workers, initializer=_init_worker, initargs=(self.nice,)
        )

    def start(self) -> None:
        if self._pool is None:
            self._pool = self._new_pool()
            self._stop.clear()
            self._watcher = threading.Thread(target=self._watch, name="run-watchdog", daemon=True)
            self._watcher.start()

    @property
    def submitted(self) -> set[int]:
        """Ids of the runs handed to this pool (a copy)."""
        with self._lock:
            return set(self._submitted)

    def submit(self, run_id: int) -> None:
        """Queue run ``run_id`` (its row must be ``queued``); returns at once.

        After :meth:`shutdown` the run stays ``queued``: the next server start marks it
        interrupted, and it resumes from there (a new pool now would outlive the server).
        """
        with self._lock:
            if self._closed:
                log.warning("run %s: the server is shutting down; left queued", run_id)
                return
            self._submitted.add(run_id)
            self._retries.pop(run_id, None)
        self._dispatch(run_id)

    def _dispatch(self, run_id: int) -> None:
        # under the lock: the watchdog must never see this run's previous task as its latest
        with self._lock:
            if self._closed:  # a retry from the watchdog while the server stops: stays queued
                return
            self.start()
            self._apply(run_id)

    def _apply(self, run_id: int) -> None:
        """Hand the run to the pool (the lock held)."""
        assert self._pool is not None
        self._tasks[run_id] = self._pool.apply_async(
            execute_run,
            (run_id, self.database_url, self.busy_timeout_ms, os.getpid()),
            error_callback=lambda e: log.error("run %s: worker error: %s", run_id, e),
        )
        self._dispatched_at[run_id] = time.monotonic()

    def _watch(self) -> None:
        """Every ``watch_s``: runs whose worker process died become interrupted, and runs whose
        task ended in an exception the worker could not record are settled (see
        :meth:`_settle_failed_tasks`).

        The pool replaces a dead worker but never reports its task; without this the run
        would stay ``running`` until the next restart.
        """
        db = make_engine(self.database_url, self.busy_timeout_ms)
        factory = make_session_factory(db)
        try:
            while not self._stop.wait(self.watch_s):
                try:
                    self._stop_stalled(factory)  # first: it kills workers, see there
                    with factory.begin() as s:
                        ids = sorted(self.submitted)
                        dead = interrupt_dead_workers(s, ids)
                    if dead:
                        log.error("runs %s: their worker process died; interrupted", dead)
                    with factory.begin() as s:
                        self._settle_failed_tasks(s)
                    with factory() as s:
                        self._restart_if_stuck(s)
                except OperationalError as e:  # e.g. locked by another writer: next tick
                    log.warning("run watchdog: database unavailable (%s); retrying", db_reason(e))
                except Exception:  # keep watching through any other transient error
                    log.exception("run watchdog")
        finally:
            db.dispose()

    def _stop_stalled(self, factory: sessionmaker[Session]) -> None:
        """A run whose day in progress has not been stored ``day_timeout_s`` after the
        watchdog first saw that day (its worker hung: a solver that never returns, a worker
        stopped) becomes ``failed`` (``cancelled`` if a cancel was requested; resumable) and
        its worker is killed; the pool starts a new worker in its place.

        Timed here, from the day counter the worker stores, not by the worker itself: a hung
        worker cannot be trusted to time itself out. The first day's allowance includes the
        restore of a resumed run's history. The worker is killed first and the status written
        after: a worker hung inside a write transaction holds SQLite's lock until it dies. A
        status that cannot be written yet is written on a later tick, before dead workers are
        looked for (which would record the run as merely interrupted).
        """
        for run_id, (claim, reason) in list(self._stalled.items()):
            self._record_stalled(factory, run_id, claim, reason)
        if not self.day_timeout_s:
            return
        now = time.monotonic()
        with self._lock:  # only runs this pool is executing (another server process may own
            # a run this one handled before: it times and kills its own workers)
            ours = [r for r, task in self._tasks.items() if not task.ready()]
        with factory() as s:
            running = running_days(s, ours)
        workers = {p.pid for p in mp.active_children()}
        running = {r: v for r, v in running.items() if v[2] in workers}
        for run_id in set(self._day_seen) - set(running):
            del self._day_seen[run_id]
        for run_id, (claim, day, pid) in running.items():
            seen = self._day_seen.get(run_id)
            if seen is None or seen[:2] != (claim, day):
                self._day_seen[run_id] = (claim, day, now)
                continue
            if now - seen[2] <= self.day_timeout_s:
                continue
            with factory() as s:  # the day may have been stored a moment ago: then it is not hung
                if running_days(s, [run_id]).get(run_id, (None, None, None))[:2] != (claim, day):
                    continue
            del self._day_seen[run_id]
            reason = (
                f"day {day} did not finish within {self.day_timeout_s:g} s "
                f"(HIERCTL_DAY_TIMEOUT_S); its worker (pid {pid}) was stopped"
            )
            log.error("run %s: %s", run_id, reason)
            with contextlib.suppress(ProcessLookupError):  # a worker of our own pool (above)
                os.kill(pid, signal.SIGKILL)
            with self._lock:  # its task will never complete: the worker is gone
                self._tasks.pop(run_id, None)
                self._dispatched_at.pop(run_id, None)
                self._retries.pop(run_id, None)
                # the pool is starting a worker in its place: runs queued behind the killed
                # one wait for it, which is no sign of a stuck pool (_restart_if_stuck)
                for other in self._dispatched_at:
                    self._dispatched_at[other] = now
            self._stalled[run_id] = (claim, reason)
            self._record_stalled(factory, run_id, claim, reason)

    def _record_stalled(
        self, factory: sessionmaker[Session], run_id: int, claim: str, reason: str
    ) -> None:
        """Write the status of a run whose hung worker was killed (raises while the database
        is unavailable; the run stays pending for the next tick)."""
        with factory.begin() as s:
            status = fail_stalled(s, run_id, claim, reason)
        del self._stalled[run_id]
        if status:
            log.error("run %s: %s after its stalled day", run_id, status)

    def _failed_tasks(self) -> dict[int, tuple[AsyncResult, BaseException]]:
        """Tasks that ended in an exception (the worker returns normally otherwise); tasks that
        returned are forgotten."""
        failed = {}
        with self._lock:
            for run_id, task in list(self._tasks.items()):
                if not task.ready():
                    continue
                try:
                    task.get(0)
                except Exception as e:
                    failed[run_id] = (task, e)
                else:
                    del self._tasks[run_id]
                    self._retries.pop(run_id, None)
                    self._dispatched_at.pop(run_id, None)
        return failed

    def _forget(self, run_id: int, task: AsyncResult) -> bool:
        """Stop tracking ``task``; False if a newer task of the run replaced it meanwhile."""
        with self._lock:
            if self._tasks.get(run_id) is not task:
                return False
            del self._tasks[run_id]
            self._retries.pop(run_id, None)
            self._dispatched_at.pop(run_id, None)
            return True

    def _settle_failed_tasks(self, s: Session) -> None:
        """A task raises only :class:`~app.runner.DatabaseUnavailable` (execute_run records
        every other error itself): the worker could not write to the database, e.g. SQLite
        locked beyond the busy timeout by another process. Nothing stored is lost. Then either

        - its claim failed and the run is still ``queued``: claim it again, waiting
          ``watch_s`` × 2^attempts (at most :data:`RETRY_MAX_S`), so it starts once the
          database is free; after :data:`CLAIM_ATTEMPTS` the run fails (resumable);
        - or the run could not record a day or its end and is ``running`` under the worker's
          claim with no worker: it becomes interrupted, resumable from its last stored day
          (cancelled, if a cancel was requested).
        """
        now = time.monotonic()
        for run_id, (task, exc) in self._failed_tasks().items():
            if not isinstance(exc, DatabaseUnavailable):  # the pool's own failure
                if self._forget(run_id, task):
                    log.error("run %s: its task failed outside the run: %s", run_id, exc)
                continue
            if exc.claim is not None:
                # settle first, forget after: while the database is still locked the update
                # raises, and the task stays tracked for the next tick (the claim guards a
                # run claimed again meanwhile)
                status = settle_unrecorded(s, run_id, exc.claim, exc.reason)
                if self._forget(run_id, task) and status:
                    log.error(
                        "run %s: its worker could not write to the database (%s); %s",
                        run_id, exc.reason, status,
                    )  # fmt: skip
                continue
            if run_status(s, run_id) != "queued":  # cancelled or deleted while waiting
                self._forget(run_id, task)
                continue
            with self._lock:
                if self._tasks.get(run_id) is not task:
                    continue  # resubmitted meanwhile
                attempts, due = self._retries.get(run_id, (0, 0.0))
                if not due:  # first seen failed: schedule the next claim
                    attempts += 1
                    wait = min(RETRY_MAX_S, self.watch_s * 2 ** (attempts - 1))
                    self._retries[run_id] = (attempts, now + wait)
                    if attempts < CLAIM_ATTEMPTS:
                        log.warning(
                            "run %s: its claim failed (%s); claiming again in %.0f s",
                            run_id, exc.reason, wait,
                        )  # fmt: skip
                        continue
                elif now < due:
                    continue
            if attempts >= CLAIM_ATTEMPTS:
                if fail_unclaimed(s, run_id, attempts, exc.reason):
                    log.error("run %s: not claimed in %s attempts; failed", run_id, attempts)
                self._forget(run_id, task)
                continue
            with self._lock:
                self._retries[run_id] = (attempts, 0.0)
            self._dispatch(run_id)

    def _restart_if_stuck(self, s: Session) -> None:
        """Replace a pool that takes no work: a run handed over more than ``stuck_s`` ago is
        still queued while none of this server's runs is running.

        A worker killed outright while idle (the OOM killer) leaves the pool's queue lock
        held, and one stopped or hung while idle holds it too: the other workers wait for the
        lock forever and no run would start again before a restart. The old pool is stopped
        (its workers killed after :data:`TERMINATE_TIMEOUT_S`) and its runs handed to a new one.
        """
        now = time.monotonic()
        with self._lock:
            waiting = {
                run_id
                for run_id, task in self._tasks.items()
                if not task.ready() and now - self._dispatched_at.get(run_id, now) > self.stuck_s
            }
        if not waiting:
            return
        status = run_statuses(s, self.submitted)
        if "running" in status.values():  # the workers are busy, not stuck
            return
        stuck = sorted(r for r in waiting if status.get(r) == "queued")
        if not stuck:
            return
        log.error(
            "runs %s were handed to the run workers more than %.0f s ago and none has started "
            "while no run is running: the pool is stuck (a worker killed or hung while idle "
            "holds its queue lock); replacing it",
            stuck,
            self.stuck_s,
        )
        with self._lock:  # held throughout: no submit may start a pool meanwhile
            if self._closed or self._pool is None:
                return
            old, self._pool = self._pool, None
            _stop_pool(old)
            self._pool = self._new_pool()
            for run_id, task in list(self._tasks.items()):
                if not task.ready() and status.get(run_id) == "queued":
                    self._apply(run_id)

    def shutdown(self) -> None:
        """Stop the workers now; their runs are marked interrupted by the caller."""
        with self._lock:
            self._closed = True
        self._stop.set()
        if self._watcher is not None:
            self._watcher.join(timeout=10)
            self._watcher = None
        if self._pool is not None:
            pool, self._pool = self._pool, None
            _stop_pool(pool)


def _stop_pool(pool: Pool) -> None:
    """Stop ``pool`` and its workers now. If it has not stopped within
    :data:`TERMINATE_TIMEOUT_S` (a worker SIGKILLed, stopped or hung while idle holds the
    pool's queue lock: ``terminate`` waits for it forever), kill every child process: the
    caller makes sure no other pool exists at that moment."""
    pool.close()
    stopper = threading.Thread(target=lambda: (pool.terminate(), pool.join()), daemon=True)
    stopper.start()
    stopper.join(TERMINATE_TIMEOUT_S)
    if stopper.is_alive():
        log.error("run workers did not stop within %.0f s; killing them", TERMINATE_TIMEOUT_S)
        for child in mp.active_children():
            child.kill()
