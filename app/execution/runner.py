"""The task that executes one stored run on a Dask worker: day by day, one commit per day.

It takes the run's lease (``claim``, or ``take_over`` of a run whose lease expired: its last
worker was lost), rebuilds the engine from the stored config and history (app/execution/history.py),
and runs the remaining days. A thread renews the lease while a day runs. Each day is ONE
transaction whose first statement proves the lease is still ours, so a task that lost its
lease (its worker was taken for dead and the run resumed elsewhere) stops without writing:
a run never executes twice at once. Between days it honours a cancel request and stops,
``interrupted``, when its worker is closing (the scheduler is gone or the worker restarts).

A database that refuses a write (SQLite locked, PostgreSQL restarting) is waited for: the
day's result stays in memory and is written once it can be; nothing stored is lost.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from sqlalchemy import delete, select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.db import identity, store
from app.db.models import EdgeBoundRow, EventRow, RunRow, TraceRow, utcnow
from app.db.session import db_reason, make_engine, make_session_factory
from app.errors import public_reason
from app.execution import faults, lifecycle
from app.execution.history import day_bounds, level0_history, restore_history, start_bounds
from app.status import RunStatus
from sim.config import RunConfig
from sim.engine import Engine
from sim.quality import day_quality_of

if TYPE_CHECKING:
    from app.settings import Settings

LEASE_S = 30.0  # a lease not renewed for this long has expired: its worker is taken for lost
ATTEMPTS = 3  # claims of one run per queueing: a run that loses its worker more often fails
DB_WAIT_S = 300.0  # how long a write waits for an unavailable database before giving up

log = logging.getLogger("hierctl.runner")
T = TypeVar("T")


class Stop(Exception):
    """The lease is no longer ours: the run was taken over, interrupted or deleted."""


def _when_available(write: Callable[[], T], what: str, wait_s: float = DB_WAIT_S) -> T:
    """``write()``, retried while the database is unavailable (backoff 0.5 s → 30 s)."""
    t0, pause = time.monotonic(), 0.5
    while True:
        try:
            return write()
        except OperationalError as e:
            if time.monotonic() - t0 > wait_s:
                raise
            log.warning(
                "%s: database unavailable (%s); retrying in %.1f s", what, db_reason(e), pause
            )
            time.sleep(pause)
            pause = min(30.0, pause * 2)


def _worker() -> tuple[str | None, bool]:
    """The Dask worker we run on (its address) and whether it is closing (None, False
    outside Dask: a direct call from a test or a benchmark)."""
    try:
        from distributed import get_worker
        from distributed.core import Status

        w = get_worker()
    except (ImportError, ValueError):
        return None, False
    return w.address, w.status not in (Status.running, Status.paused)


def _scheduler_answers(timeout_s: float = 2.0) -> bool:
    """Whether our worker's scheduler accepts a connection now. A worker closes with its
    nanny when its scheduler's stream breaks (distributed has no reconnection), or when it
    is stopped or restarted; only in the first case does the scheduler not answer, and the
    run's interrupt is then the scheduler's loss, which the supervisor heals. (A scheduler
    restarted within the moments until the day boundary reads as "still answered".)"""
    try:
        from distributed import get_worker
        from distributed.comm.addressing import get_address_host_port

        host, port = get_address_host_port(get_worker().scheduler.address)
        socket.create_connection((host, port), timeout_s).close()
    except (ImportError, ValueError):
        return True  # outside Dask: no scheduler to lose
    except OSError:
        return False
    return True


class _Lease(threading.Thread):
    """Renews the run's lease every third of its length until stopped; sets ``lost`` when
    the run is no longer held under this claim."""

    def __init__(self, factory: sessionmaker[Session], run_id: int, claim: str, lease_s: float):
        super().__init__(name=f"lease-run-{run_id}", daemon=True)
        self.factory, self.run_id, self.claim, self.lease_s = factory, run_id, claim, lease_s
        self.done, self.lost = threading.Event(), threading.Event()

    def run(self) -> None:
        while not self.done.wait(self.lease_s / 3):
            try:
                with self.factory.begin() as s:
                    held = lifecycle.renew(s, self.run_id, self.claim, self.lease_s)
                if not held:
                    self.lost.set()
                    return
            except OperationalError as e:  # the next renewal may get through in time
                log.warning(
                    "run %s: lease not renewed (%s)",
                    self.run_id,
                    db_reason(e),
                    extra={"run_id": self.run_id},
                )


def take_lease(
    factory: sessionmaker[Session],
    run_id: int,
    claim: str,
    generation: int | None,
    attempt: int | None,
    lease_s: float,
    attempts: int = ATTEMPTS,
) -> bool:
    """Take the run's lease for the task queued as (``generation``, ``attempt``); False if
    the task has nothing to do (the run was cancelled, deleted, queued again, or is held).

    A run ``running`` under a live lease is waited for once: this task may be Dask's re-run
    of one whose worker died, which takes the run over when the dead worker's lease expires;
    a lease renewed meanwhile belongs to a live worker, and the task leaves the run to it.
    """
    address, _ = _worker()
    holder = lifecycle.Holder(claim, address, os.getpid())
    seen = None
    while True:
        with factory.begin() as s:
            row = s.execute(
                select(
                    RunRow.status,
                    RunRow.generation,
                    RunRow.attempt,
                    RunRow.claim,
                    RunRow.lease_expires_at,
                ).where(RunRow.id == run_id)
            ).one_or_none()
            if row is None or (generation is not None and row.generation != generation):
                return False
            seen_at = {"generation": row.generation, "attempt": row.attempt}
            if row.status == RunStatus.QUEUED:
                if attempt is not None and row.attempt != attempt:
                    return False
                if lifecycle.acquire(s, run_id, holder, lease_s=lease_s, **seen_at):
                    return True
                continue  # claimed by another task meanwhile: look again
            if row.status != RunStatus.RUNNING or (
                attempt is not None and row.attempt not in (attempt, attempt + 1)
            ):
                return False
            if lifecycle.lease_expired(row.lease_expires_at):
                if row.attempt >= attempts:
                    error = f"its worker was lost {row.attempt} times; POST .../resume"
                    lifecycle.expire(s, run_id, row.claim, "fail", error=error, **seen_at)
                    return False
                if lifecycle.take_over(
                    s, run_id, holder, expired_claim=row.claim, lease_s=lease_s, **seen_at
                ):
                    log.warning(
                        "run %s: took over from a lost worker", run_id, extra={"run_id": run_id}
                    )
                    return True
                continue
            if seen is not None and row.lease_expires_at != seen:
                return False  # renewed: a live worker holds it
            seen = row.lease_expires_at
            wait = (row.lease_expires_at - utcnow()).total_seconds() + 0.2
        time.sleep(min(lease_s + 1.0, max(0.1, wait)))


@dataclass(frozen=True)
class WorkerConfig:
    """What a run's task needs of the service, handed to it with the task and used as given
    (no variable of the worker's environment overrides it): the database and the lease's
    terms."""

    database_url: str
    lease_s: float = LEASE_S
    busy_timeout_ms: int = 30_000
    attempts: int = ATTEMPTS
    database_id: str | None = None  # the server's database (app/db/identity.py); None: unchecked

    @classmethod
    def of(
        cls, settings: Settings, database_url: str, database_id: str | None = None
    ) -> WorkerConfig:
        """The server's settings for its tasks, on the database at ``database_url`` whose
        identity is ``database_id``."""
        return cls(
            database_url,
            lease_s=settings.lease_s,
            busy_timeout_ms=settings.sqlite_busy_timeout_ms,
            attempts=settings.run_attempts,
            database_id=database_id,
        )


def execute_run(
    run_id: int,
    config: WorkerConfig,
    generation: int | None = None,
    attempt: int | None = None,
) -> str:
    """Run (or resume) run ``run_id`` to its last day on ``config``'s database; returns what
    the task did. Raises :class:`~app.db.identity.WrongDatabase` (the task fails, and the
    supervisor fails the run with that reason) if the URL reaches another database."""
    lease_s, attempts = config.lease_s, config.attempts
    db = make_engine(config.database_url, config.busy_timeout_ms)
    factory = make_session_factory(db)
    claim = str(uuid.uuid4())
    try:
        if (expected := config.database_id) is not None:
            _when_available(lambda: identity.check(db, expected), f"run {run_id}: its database")
        ours = _when_available(
            lambda: take_lease(factory, run_id, claim, generation, attempt, lease_s, attempts),
            f"run {run_id}: claim",
        )
        if not ours:
            return "skipped"
        lease = _Lease(factory, run_id, claim, lease_s)
        lease.start()
        try:
            return _execute(factory, run_id, claim, lease)
        except Stop:
            return "stopped"
        except OperationalError as e:  # unavailable beyond DB_WAIT_S: the lease expires, and
            # the supervisor resumes the run once the database is back (or interrupts it)
            log.error(
                "run %s: database unavailable (%s); left to expire",
                run_id,
                db_reason(e),
                extra={"run_id": run_id},
            )
            return "lost"
        except Exception as e:
            # the traceback goes to the worker's log; the run keeps a short reason only
            log.error(
                "run %s failed:\n%s", run_id, traceback.format_exc(), extra={"run_id": run_id}
            )
            error = public_reason(f"{type(e).__name__}: {e}")
            _when_available(
                lambda: _finish(factory, run_id, claim, "fail", error),
                f"run {run_id}: recording its failure",
            )
            return "failed"
        finally:
            lease.done.set()
    finally:
        db.dispose()


def _finish(
    factory: sessionmaker[Session],
    run_id: int,
    claim: str,
    action: lifecycle.Finish,
    error: str | None = None,
    cause: lifecycle.Cause | None = None,
) -> bool:
    with factory.begin() as s:
        return lifecycle.finish(s, run_id, claim, action, error=error, cause=cause)


def _cancel_requested(factory: sessionmaker[Session], run_id: int, claim: str) -> bool | None:
    """Whether a cancel is pending; None if the run is no longer held under ``claim``."""
    with factory() as s:
        return s.scalar(
            select(RunRow.cancel_requested).where(RunRow.id == run_id, RunRow.claim == claim)
        )


def _own(s: Session, run_id: int, claim: str, lease_s: float, **values: object) -> None:
    """The first statement of every write: the lease renewed (a guarded UPDATE), atomic
    with what follows (on SQLite it takes the write lock): no day is written for a run that
    is no longer ours."""
    if not lifecycle.renew(s, run_id, claim, lease_s, updated_at=utcnow(), **values):
        raise Stop


def _execute(factory: sessionmaker[Session], run_id: int, claim: str, lease: _Lease) -> str:
    with factory() as s:
        run = s.get(RunRow, run_id)
        if run is None or run.claim != claim:
            raise Stop
        cfg = RunConfig.model_validate(run.config)
        first, last, done, attempt = run.first_day, run.last_day, run.days_done, run.attempt
        engine = Engine(cfg)
        obs = store.observations(s, run_id)
        restore_history(engine, obs, level0_history(s, run, cfg))
        stored_days = sorted(set(s.scalars(select(TraceRow.day).where(TraceRow.run_id == run_id))))
    next_day = first + done
    if stored_days and stored_days[-1] != next_day - 1:
        raise RuntimeError(f"stored days {stored_days} do not end at day {next_day - 1}")

    def start() -> None:
        with factory.begin() as s:
            _own(s, run_id, claim, lease.lease_s)
            if done == 0 and engine.edges:
                # a run stopped before its first day kept these rows: rewrite them, the
                # history they come from is the same
                s.execute(
                    delete(EdgeBoundRow).where(
                        EdgeBoundRow.run_id == run_id, EdgeBoundRow.day == first - 1
                    )
                )
                store.add_bounds(s, run_id, start_bounds(engine, first - 1))
            data = {"from_day": next_day, "to_day": last, "samples": len(obs)}
            if attempt > 1:  # this claim took the run over from a lost worker
                data["taken_over"] = True
            s.add(EventRow(run_id=run_id, kind="run_started", day=next_day, data=data))

    def end(
        action: lifecycle.Finish, error: str | None = None, cause: lifecycle.Cause | None = None
    ) -> None:
        what = f"run {run_id}: {action}"
        _when_available(lambda: _finish(factory, run_id, claim, action, error, cause), what)

    def released() -> bool:  # a test's pause (app.execution.faults) ends with what ends the run:
        # a lost lease, a closing worker, a cancel (True) or a run no longer ours (None)
        if lease.lost.is_set() or _worker()[1]:
            return True
        return _cancel_requested(factory, run_id, claim) is not False

    _when_available(start, f"run {run_id}: start")
    faults.between_days(next_day - 1, last, run_id, cfg.seed, attempt, released)
    for day in range(next_day, last + 1):
        if lease.lost.is_set():
            raise Stop
        address, closing = _worker()
        if closing:
            lost = not _scheduler_answers()
            why = "its scheduler did not answer" if lost else "its scheduler still answered"
            cause = lifecycle.SCHEDULER_LOST if lost else lifecycle.WORKER_CLOSED
            end("interrupt", error=f"its Dask worker {address} closed before day {day} "
                f"({why}); POST .../resume", cause=cause)  # fmt: skip
            return "interrupted"
        cancel = _when_available(lambda: _cancel_requested(factory, run_id, claim), "cancel?")
        if cancel is None:
            raise Stop
        if cancel:
            end("stop_cancelled")
            return "cancelled"
        t0 = time.perf_counter()
        result = engine.run_day(day)
        wall = time.perf_counter() - t0

        def store_day(day: int = day, result: Any = result, wall: float = wall) -> None:
            with factory.begin() as s:  # the day's one transaction
                _own(s, run_id, claim, lease.lease_s, days_done=day - first + 1,
                     day_started_at=utcnow())  # fmt: skip
                store.store_day(
                    s, run_id, result, day_bounds(engine, day), wall,
                    engine.sa1.settings.directed, day_quality_of(result, cfg),
                )  # fmt: skip

        _when_available(store_day, f"run {run_id}: day {day}")
        log.info(
            "run %s: day %s stored (%.1f s)",
            run_id,
            day,
            wall,
            extra={"run_id": run_id, "day": day},
        )
        faults.between_days(day, last, run_id, cfg.seed, attempt, released)
    end("succeed")
    return "succeeded"
