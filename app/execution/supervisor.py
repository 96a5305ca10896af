"""The run supervisor: keeps the database's runs and the cluster's tasks in step."""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from datetime import timedelta
from typing import TYPE_CHECKING, Any

from distributed import Client, Future, fire_and_forget
from sqlalchemy import select
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.db.models import RunRow, utcnow
from app.db.session import db_reason
from app.execution import cluster, lifecycle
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
    at: float = field(default_factory=time.monotonic)  # submitted (monotonic clock)


def scheduler_task_states(
    keys: list[str], dask_scheduler: Any = None
) -> dict[str, tuple[str, str | None] | None]:
    """On the scheduler (``Client.run_on_scheduler``): each key's state and, if it is
    processing, the worker it was given to; None for a key the scheduler does not know."""
    out: dict[str, tuple[str, str | None] | None] = {}
    for key in keys:
        ts = dask_scheduler.tasks.get(key)
        worker = ts.processing_on.address if ts is not None and ts.processing_on else None
        out[key] = None if ts is None else (ts.state, worker)
    return out


def worker_task_states(keys: list[str], dask_worker: Any = None) -> dict[str, str | None]:
    """On a worker (``Client.run``): each key's state there, None if it does not know it."""
    tasks = dask_worker.state.tasks
    return {key: tasks[key].state if key in tasks else None for key in keys}


class Supervisor:
    """Keeps the database's runs and the cluster's tasks in step, every ``watch_s``; not in
    the data path (the tasks read and write the database themselves). Each tick submits the
    queued runs (``fire_and_forget``), takes over runs whose lease expired (or interrupts
    them with no scheduler), fails days past the settings' day timeout (restarting their
    worker) and queued runs whose task could not start. It heals a scheduler's loss: once a
    scheduler answers again it resumes the runs that loss interrupted (at most the settings'
    ``auto_resumes`` times per queueing), registers the workers' plugins on a new scheduler,
    and submits again a task the scheduler lost (unknown to it, or given to a worker that
    does not have it). ``runs`` limits it to some runs (a study's); by default it adopts
    every run of the database, as a restarted server must.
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
        self.auto_resumes = settings.auto_resumes
        self.json_logs = settings.log_format == "json"  # a new scheduler gets the plugin too
        # a task submitted this long ago that the scheduler does not run is lost; at most
        # one look every so often (one call to the scheduler, one per worker concerned)
        self.lost_after_s = worker.lease_s
        self._lost_checked = time.monotonic()
        self._scheduler_id: str | None = None  # of the scheduler last seen
        self._not_healed: set[tuple[int, int]] = set()  # (run, generation) left interrupted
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
        began = time.monotonic()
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
        if self.connected():
            self._scheduler_seen()
            self._heal_interrupted()
        watched: set[str] = set()  # keys whose run no live lease vouches for
        for r in rows:
            if r.status == RunStatus.QUEUED:
                watched.add(task_key(r.id, r.generation, r.attempt))
                self.submit(r.id, r.generation, r.attempt)
            elif (
                self.day_timeout_s
                and r.day_started_at is not None
                and (now - r.day_started_at > timedelta(seconds=self.day_timeout_s))
            ):
                self._stop_hung(r.id, r.claim, r.worker, r.first_day + r.days_done)
            elif lease_expired(r.lease_expires_at, now):
                if self.connected():
                    watched.add(task_key(r.id, r.generation, r.attempt))
                    self.submit(r.id, r.generation, r.attempt, priority=1)
                    continue
                error = "its worker was lost while the Dask scheduler was unreachable"
                with self.factory.begin() as s:
                    if lifecycle.expire(
                        s, r.id, r.claim, "interrupt", error=f"{error}; POST .../resume",
                        cause=lifecycle.SCHEDULER_LOST,
                    ):  # fmt: skip
                        log.error("run %s: %s; interrupted", r.id, error)
        self._forget_lost(watched, began)  # submitted again by the next tick

    def _scheduler_seen(self) -> None:
        """Notice another scheduler (restarted, or a new client's): it knows no plugins
        (distributed keeps them in the scheduler's memory), so register ours again."""
        try:
            sid = self.client.scheduler_info(n_workers=0).get("id")
        except Exception as e:  # lost again meanwhile: the next tick looks again
            log.warning("supervisor: no scheduler identity (%s)", e)
            return
        if sid == self._scheduler_id:
            return
        if self._scheduler_id is not None:
            log.warning("supervisor: a new Dask scheduler (%s); healing its runs", sid)
            cluster.register_plugins(self.client, self.json_logs)
        self._scheduler_id = sid

    def _heal_interrupted(self) -> None:
        """Resume the runs the scheduler's loss interrupted (their event's cause says so;
        not a user's cancel, a server's shutdown or a closed worker), now that a scheduler
        answers, each at most ``auto_resumes`` times per queueing; each resume is an
        event of the run (``auto_resume``)."""
        if not self.auto_resumes:
            return
        stmt = select(RunRow.id, RunRow.generation).where(
            RunRow.status == RunStatus.INTERRUPTED.value, RunRow.cancel_requested.is_(False)
        )
        if self.runs is not None:
            stmt = stmt.where(RunRow.id.in_(self.runs))
        with self.factory() as s:
            rows = [
                r for r in s.execute(stmt).all() if (r.id, r.generation) not in self._not_healed
            ]
        for r in rows:
            with self.factory.begin() as s:
                done = lifecycle.scheduler_loss_resumes(s, r.id)
                if done is None or done >= self.auto_resumes:
                    self._not_healed.add((r.id, r.generation))
                    if done is not None:
                        log.error("run %s: interrupted by the scheduler's loss after %d "
                                  "automatic resumes; left interrupted (POST .../resume)",
                                  r.id, done)  # fmt: skip
                    continue
                if not lifecycle.auto_resume(s, r.id, generation=r.generation, resumes=done + 1):
                    continue  # resumed, cancelled or deleted meanwhile
            log.warning("run %s: interrupted by the scheduler's loss; resumed automatically "
                        "(%d of %d)", r.id, done + 1, self.auto_resumes)  # fmt: skip
            self.submit(r.id, r.generation + 1, 0, priority=1)  # as a take-over: it was
            # under way, it goes before the queued runs not yet started

    def _forget_lost(self, watched: set[str], began: float) -> None:
        """Cancel and forget our tasks of ``watched`` keys (queued runs, runs whose lease
        expired) submitted ``lost_after_s`` before this tick ``began`` (never one of this
        tick's, which the scheduler may not have yet) that the scheduler lost: it does not
        know the key (a restart) or has it processing on a worker that does not (issue 15:
        after nanny restarts a task stayed "processing" that no worker ran). A run held
        under a live lease is never watched: its task runs, whatever the scheduler says."""
        if began - self._lost_checked < self.lost_after_s or not self.connected():
            return
        self._lost_checked = began
        with self._lock:
            old = {
                k: t
                for k, t in self.futures.items()
                if k in watched and t.at < began - self.lost_after_s and not t.future.done()
            }
        if not old:
            return
        try:
            lost = self._lost_keys(sorted(old))
        except Exception as e:  # the scheduler went away meanwhile: look again later
            log.warning("supervisor: could not ask the scheduler for its tasks (%s)", e)
            return
        for key in lost:
            log.warning("run %s: its task %s is not live on the scheduler; submitting it "
                        "again", old[key].run_id, key)  # fmt: skip
            self.client.cancel([old[key].future], force=True)
            with self._lock:
                self.futures.pop(key, None)

    def _lost_keys(self, keys: list[str]) -> list[str]:
        states = self.client.run_on_scheduler(scheduler_task_states, keys)
        lost = [k for k in keys if states.get(k) is None]
        by_worker: dict[str, list[str]] = {}
        for k in keys:
            state = states.get(k)
            if state is not None and state[0] == "processing":
                if state[1] is None:
                    lost.append(k)
                else:
                    by_worker.setdefault(state[1], []).append(k)
        for worker, wkeys in by_worker.items():
            answer = self.client.run(worker_task_states, wkeys, workers=[worker], on_error="return")
            held = answer.get(worker)
            if isinstance(held, dict):  # else the worker did not answer: the scheduler
                # will remove it and reschedule its tasks itself
                lost += [k for k in wkeys if held.get(k) is None]
        return sorted(lost)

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
                if lifecycle.interrupt(s, run_id, error, cause=lifecycle.SERVER_STOPPED):
                    stopped.append(run_id)
        return stopped
