"""The run supervisor: keeps the database's runs and the cluster's tasks in step."""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from datetime import timedelta
from typing import TYPE_CHECKING

from distributed import Client, Future, fire_and_forget
from sqlalchemy import select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.db.models import RunRow, utcnow
from app.db.session import db_reason
from app.execution import lifecycle
from app.execution.lifecycle import ACTIVE, lease_expired
from app.execution.runner import WorkerConfig, execute_run
from app.status import RunStatus

if TYPE_CHECKING:
    from app.settings import Settings

log = logging.getLogger("hierctl.supervisor")


def task_key(run_id: int, generation: int, attempt: int) -> str:
    """One key per (run, queueing, claim): every supervisor that sees the same state submits
    the same key, and the scheduler runs it once."""
    return f"hierctl-run-{run_id}-{generation}-{attempt}"


@dataclass(frozen=True)
class Task:
    """A submitted task: the run and the (generation, attempt) it was queued as, as read
    from the run's columns (never parsed back from the task's key), and its future."""

    run_id: int
    generation: int
    attempt: int
    future: Future[str]


class Supervisor:
    """Keeps the database's runs and the cluster's tasks in step, every ``watch_s``; not in
    the data path (the tasks read and write the database themselves). Each tick submits the
    queued runs (``fire_and_forget``), takes over runs whose lease expired (or interrupts
    them with no scheduler), fails days past the settings' day timeout (restarting their
    worker) and queued runs whose task could not start. ``runs`` limits it to some runs (a
    study's); by default it adopts every run of the database, as a restarted server must.
    """

    def __init__(
        self,
        client: Client,
        factory: sessionmaker[Session],
        worker: WorkerConfig,
        settings: Settings,
        *,
        watch_s: float = 2.0,
        runs: frozenset[int] | None = None,
        scheduler: str | None = None,
    ) -> None:
        self.client, self.factory, self.worker = client, factory, worker  # worker: each task's
        self.scheduler = scheduler  # reconnect to it if the client gave up on it
        self._own_client: Client | None = None
        self.day_timeout_s = settings.day_timeout_s
        self.watch_s, self.runs = watch_s, runs
        self.futures: dict[str, Task] = {}  # of execute_run, by key
        self.submitted: set[int] = set()  # every run this supervisor handed to the cluster
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._watch, name="run-supervisor", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        if self._own_client is not None:
            self._own_client.close()

    def _watch(self) -> None:
        while not self._stop.wait(self.watch_s):
            try:
                self.tick()
            except OperationalError as e:  # e.g. locked by another writer: next tick
                log.warning("supervisor: database unavailable (%s); retrying", db_reason(e))
            except Exception:  # keep supervising through any other transient error
                log.exception("supervisor")

    def connected(self) -> bool:
        """Whether tasks can be submitted now. A client that gave up on its scheduler (down
        longer than the client's reconnect timeout) is replaced by a new one once the
        scheduler answers again."""
        if self.client.status == "running":
            return True
        if self.scheduler and self.client.status in ("closed", "closing", "failed"):
            try:
                client = Client(self.scheduler, timeout="5s")
            except (OSError, TimeoutError):
                return False
            if self._own_client is not None:
                self._own_client.close()
            self.client = self._own_client = client
            with self._lock:
                self.futures.clear()  # they belonged to the old client
            log.warning("supervisor: connected to the scheduler %s again", self.scheduler)
            return True
        return False

    def submit(self, run_id: int, generation: int, attempt: int, priority: int = 0) -> None:
        """Hand the run, queued as (``generation``, ``attempt``), to the cluster (once).
        A take-over gets ``priority`` 1: a run that lost its worker goes before the queued
        runs not yet started (Dask runs equal priorities in submission order)."""
        key = task_key(run_id, generation, attempt)
        with self._lock:
            if key in self.futures or not self.connected():
                return
            future = self.client.submit(
                execute_run, run_id, self.worker, generation, attempt,
                key=key, pure=False, priority=priority,
            )  # fmt: skip
            fire_and_forget(future)
            self.futures[key] = Task(run_id, generation, attempt, future)
            self.submitted.add(run_id)

    def submit_queued(self, run_id: int) -> None:
        """Submit a run the API just queued, without waiting for the next tick."""
        with self.factory() as s:
            row = s.execute(
                select(RunRow.generation, RunRow.attempt).where(
                    RunRow.id == run_id, RunRow.status == RunStatus.QUEUED.value
                )
            ).one_or_none()
        if row is not None:
            self.submit(run_id, row.generation, row.attempt)

    def tick(self) -> None:
        self._settle_futures()
        stmt = select(
            RunRow.id, RunRow.status, RunRow.generation, RunRow.attempt, RunRow.claim,
            RunRow.lease_expires_at, RunRow.day_started_at, RunRow.worker,
            RunRow.first_day, RunRow.days_done,
        ).where(RunRow.status.in_([s.value for s in ACTIVE]))  # fmt: skip
        if self.runs is not None:
            stmt = stmt.where(RunRow.id.in_(self.runs))
        with self.factory() as s:
            rows = s.execute(stmt.order_by(RunRow.id)).all()
        now = utcnow()
        for r in rows:
            if r.status == RunStatus.QUEUED:
                self.submit(r.id, r.generation, r.attempt)
            elif (
                self.day_timeout_s
                and r.day_started_at is not None
                and (now - r.day_started_at > timedelta(seconds=self.day_timeout_s))
            ):
                self._stop_hung(r.id, r.claim, r.worker, r.first_day + r.days_done)
            elif lease_expired(r.lease_expires_at, now):
                if self.connected():
                    self.submit(r.id, r.generation, r.attempt, priority=1)
                    continue
                error = "its worker was lost while the Dask scheduler was unreachable"
                with self.factory.begin() as s:
                    if lifecycle.expire(
                        s, r.id, r.claim, "interrupt", error=f"{error}; POST .../resume"
                    ):
                        log.error("run %s: %s; interrupted", r.id, error)

    def _stop_hung(self, run_id: int, claim: str, worker: str | None, day: int) -> None:
        reason = (f"day {day} did not finish within {self.day_timeout_s:g} s "
                  f"(HIERCTL_DAY_TIMEOUT_S); its worker {worker} was restarted")  # fmt: skip
        with self.factory.begin() as s:
            error = f"{reason}; POST .../resume"
            if not lifecycle.finish(s, run_id, claim, "fail", error=error, reported=reason):
                return
        log.error("run %s: %s", run_id, reason)
        if worker and self.connected():  # in the background: a nanny kills a stopped
            # worker only after its own timeout
            threading.Thread(target=self._restart, args=(worker,), daemon=True).start()

    def _restart(self, address: str) -> None:
        try:
            self.client.restart_workers([address], timeout=60, raise_for_error=False)
        except Exception as e:
            log.error("worker %s could not be restarted: %s", address, e)

    def _settle_futures(self) -> None:
        """Forget finished tasks; a task that raised for a run still queued as it was
        submitted could not start: the run fails with the reason (resumable)."""
        with self._lock:
            done = {k: t for k, t in self.futures.items() if t.future.done()}
            for k in done:
                del self.futures[k]
        for task in done.values():
            if task.future.status != "error":
                continue
            exc = task.future.exception()
            with self.factory.begin() as s:
                if lifecycle.fail_queued(
                    s,
                    task.run_id,
                    generation=task.generation,
                    attempt=task.attempt,
                    error=f"its task failed: {exc}; POST .../resume",
                ):
                    log.error("run %s: its task failed: %s", task.run_id, exc)

    def interrupt_submitted(self) -> list[int]:
        """On an embedded cluster's shutdown: this supervisor's active runs → interrupted
        (their workers stop with the cluster); resumable from the last stored day."""
        if not self.submitted:
            return []
        error = "the server stopped before the run finished; POST .../resume"
        stopped = []
        with self.factory.begin() as s:
            for run_id in sorted(self.submitted):
                if lifecycle.interrupt(s, run_id, error):
                    stopped.append(run_id)
        return stopped
