"""Execute one stored run in a worker process: engine day by day, one commit per day.

The worker claims the run (queued → running, with a fresh claim token), rebuilds the engine
from the stored config, restores the learning history (SA1's samples from the stored edge
observations; SA0's α̂ and DM0's safe sets replayed from the stored traces), then runs the
remaining days. Each day is written in ONE transaction that first checks the claim, so a
worker left behind by a dead server (its run marked interrupted meanwhile) stops without
writing. Between days it honours a cancel request.
"""

from __future__ import annotations

import os
import time
import traceback
import uuid
from collections.abc import Iterable

import numpy as np
from sqlalchemy import delete, select, update
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from app.db import store
from app.db.models import EdgeBoundRow, EdgeObservationRow, EventRow, RunRow, TraceRow, utcnow
from app.db.session import db_reason, make_engine, make_session_factory
from controllers.frame import EdgeFrame
from controllers.safe_set import SafeSet, StoredTrajectory
from sim.config import RunConfig
from sim.engine import Engine
from sim.results import EdgeDayBounds, EdgeLearning


class Stop(Exception):
    """The run is no longer ours (interrupted by a restart, deleted) or was cancelled."""


def restore_history(
    engine: Engine, observations: Iterable[EdgeObservationRow], traces: Iterable[TraceRow] = ()
) -> int:
    """Feed the stored history to a fresh engine; returns the number of SA1 samples.

    SA1 gets every stored ô1 (the same samples it saw, so m̂1 is the same as at the end of
    the stored days). Level 0 replays each stored traversal as the vehicle process handed it
    over at the end of the edge: SA0's least-squares α estimate (eq. alphaestimate, exact) and
    DM0's safe set SS^{r+1} = SS^r ∪ the executed trajectory. The stored trace keeps the
    arrival state at rest (v = 0, where the engine saw v ≤ stop_speed), so the restored last
    point of each safe-set trajectory differs from the original by that speed.
    """
    n = 0
    for o in observations:
        engine.sa1.add_sample(o.from_node, o.to_node, o.time, o.energy)
        rec = engine.edges.setdefault(f"{o.i}-{o.j}", EdgeLearning(o.i, o.j))
        rec.observations.append((o.day, o.vehicle, o.time, o.energy))
        n += 1
    for tr in traces:
        if tr.data is None or tr.vehicle >= len(engine.agents):
            continue
        cols = store.unpack_trace(tr.data)
        agent = engine.agents[tr.vehicle]
        for t in tr.traversals:
            _replay_traversal(engine, agent, cols, t)
    return n


def _replay_traversal(engine: Engine, agent, cols: dict[str, np.ndarray], t: dict) -> None:
    i0, i1 = int(t["trace_start"]), int(t["trace_end"])
    steps = i1 - i0
    stranded = not t["arrived"] and _stranded(cols, i1)
    # as the vehicle process does: the states before each step, then the final state (the
    # row after the steps); a strand after two or more steps drops the clipped last step
    if stranded and steps >= 2:
        idx = np.arange(i0, i1)
    elif t["arrived"] or steps >= 1:
        idx = np.arange(i0, min(i1 + 1, len(cols["t"])))
    else:
        return
    if len(idx) < 2:
        return
    edge = (int(t["from_node"]), int(t["to_node"]))
    agent.sa0.update(edge, cols["v"][idx], cols["soc"][idx])
    if not t["arrived"]:
        return  # DM0 keeps only trajectories that reached the node
    pos = engine.world.positions
    frame = EdgeFrame(
        (float(pos[edge[0], 0]), float(pos[edge[0], 1])),
        (float(pos[edge[1], 0]), float(pos[edge[1], 1])),
    )
    states = np.column_stack([cols[k][idx] for k in ("z", "y", "theta", "v", "soc")])
    inputs = np.column_stack([cols["a"][idx[:-1]], cols["delta"][idx[:-1]]])
    ss = agent.dm0.safe_sets.setdefault(edge, SafeSet(agent.settings.ss_memory))
    ss.length = frame.length
    ss.add(StoredTrajectory(frame.to_edge(states), inputs))


def _stranded(cols: dict[str, np.ndarray], row: int) -> bool:
    return row < len(cols["soc"]) and float(cols["soc"][row]) <= 0.0


def _bounds_rows(engine: Engine, day: int) -> list[tuple[int, int, EdgeDayBounds]]:
    return [
        (rec.i, rec.j, rec.bounds[-1])
        for rec in engine.edges.values()
        if rec.bounds and rec.bounds[-1].day == day
    ]


def _start_bounds(engine: Engine, day: int) -> list[tuple[int, int, EdgeDayBounds]]:
    """m̂1 before the first day (day = first_day − 1) on every edge with history."""
    m = engine.sa1.model()
    return [(r.i, r.j, EdgeDayBounds.of_edge(day, m, r.i, r.j)) for r in engine.edges.values()]


def _check_claim(s: Session, run_id: int, claim: str) -> RunRow:
    run = s.get(RunRow, run_id)
    if run is None or run.status != "running" or run.claim != claim:
        raise Stop
    return run


def _own(s: Session, run_id: int, claim: str, **values: object) -> None:
    """The first statement of every write: a guarded UPDATE, atomic with what follows.

    It takes the write lock (SQLite) and proves the run is still ours in the same
    transaction, so no day is written for a run a restart marked interrupted.
    """
    n = s.execute(
        update(RunRow)
        .where(RunRow.id == run_id, RunRow.claim == claim, RunRow.status == "running")
        .values(updated_at=utcnow(), **values)
    ).rowcount
    if not n:
        raise Stop


def _finish(
    factory: sessionmaker[Session], run_id: int, claim: str, status: str, error: str | None = None
) -> None:
    with factory.begin() as s:
        n = s.execute(
            update(RunRow)
            .where(RunRow.id == run_id, RunRow.claim == claim, RunRow.status == "running")
            .values(status=status, error=error, finished_at=utcnow(), cancel_requested=False)
        ).rowcount
        if n:
            data = {"status": status} if error is None else {"status": status, "error": error}
            s.add(EventRow(run_id=run_id, kind="run_finished", day=None, data=data))


class DatabaseUnavailable(Exception):
    """The worker could not write to the database (e.g. SQLite locked beyond the busy timeout
    by another process); the executor's watchdog settles the run (app/executor.py).

    ``claim``: the run's claim when it was claimed (it is then ``running`` under that claim),
    None when the claim itself failed (the run is still ``queued``)."""

    def __init__(self, claim: str | None, reason: str) -> None:
        super().__init__(claim, reason)  # the args rebuild it when the pool pickles it
        self.claim, self.reason = claim, reason

    def __str__(self) -> str:
        return self.reason


def execute_run(
    run_id: int, url: str, busy_timeout_ms: int = 30_000, parent_pid: int | None = None
) -> str:
    """Run (or resume) run ``run_id`` to its last day; returns the final status.

    Raises :class:`DatabaseUnavailable` when the database, not the run, failed: nothing of
    the day in progress is stored (a day is one transaction), and the run resumes from its
    last stored day."""
    db = make_engine(url, busy_timeout_ms)
    factory = make_session_factory(db)
    claim = str(uuid.uuid4())
    try:
        try:
            with factory.begin() as s:
                n = s.execute(
                    update(RunRow)
                    .where(RunRow.id == run_id, RunRow.status == "queued")
                    .values(
                        status="running",
                        claim=claim,
                        worker_pid=os.getpid(),
                        started_at=utcnow(),
                        error=None,
                        finished_at=None,
                    )
                ).rowcount
        except OperationalError as e:
            raise DatabaseUnavailable(None, db_reason(e)) from None
        if not n:
            return "skipped"  # cancelled or deleted while queued
        try:
            return _execute(factory, run_id, claim, parent_pid)
        except Stop:
            return "stopped"
        except OperationalError as e:
            raise DatabaseUnavailable(claim, db_reason(e)) from None
        except Exception as e:
            msg = f"{type(e).__name__}: {e}"
            tb = traceback.format_exc(limit=8)
            try:
                _finish(factory, run_id, claim, "failed", f"{msg}\n{tb}")
            except OperationalError as db_e:  # keep the run's own error in the message
                raise DatabaseUnavailable(
                    claim, f"{db_reason(db_e)}, while recording the run's failure: {msg}"
                ) from None
            return "failed"
    finally:
        db.dispose()


def level0_history(s: Session, run: RunRow, cfg: RunConfig) -> list[TraceRow]:
    """Traces Level 0 learned from, oldest first: the ``continue_from`` chain, then the run's.

    Each source counts up to the day its continuation started from (a source extended later
    does not leak into it). A source with another control step, or deleted, ends the chain:
    Level 0 then starts from what is left (docs/service.md).
    """
    chain: list[list[TraceRow]] = [store.traces(s, run.id)]
    child, src_id = run, run.continue_from_id
    while src_id is not None:
        src = s.get(RunRow, src_id)
        if src is None or RunConfig.model_validate(src.config).level0.dt != cfg.level0.dt:
            break
        chain.append(store.traces(s, src.id, before_day=child.first_day))
        child, src_id = src, src.continue_from_id
    return [t for part in reversed(chain) for t in part]


def _execute(
    factory: sessionmaker[Session], run_id: int, claim: str, parent_pid: int | None
) -> str:
    with factory() as s:
        run = _check_claim(s, run_id, claim)
        cfg = RunConfig.model_validate(run.config)
        first, last, done = run.first_day, run.last_day, run.days_done
        engine = Engine(cfg)
        obs = store.observations(s, run_id)
        restore_history(engine, obs, level0_history(s, run, cfg))
        stored_days = sorted(
            {d for d in s.scalars(select(TraceRow.day).where(TraceRow.run_id == run_id))}
        )
    next_day = first + done
    if stored_days and stored_days[-1] != next_day - 1:
        raise RuntimeError(f"stored days {stored_days} do not end at day {next_day - 1}")
    with factory.begin() as s:
        _own(s, run_id, claim)
        if done == 0 and engine.edges:
            # A run stopped before its first day kept these rows: rewrite them, the history
            # they come from is the same
            s.execute(
                delete(EdgeBoundRow).where(
                    EdgeBoundRow.run_id == run_id, EdgeBoundRow.day == first - 1
                )
            )
            store.add_bounds(s, run_id, _start_bounds(engine, first - 1))
        s.add(
            EventRow(
                run_id=run_id,
                kind="run_started",
                day=next_day,
                data={"from_day": next_day, "to_day": last, "samples": len(obs)},
            )
        )
    for day in range(next_day, last + 1):
        if parent_pid is not None and os.getppid() != parent_pid:
            raise Stop  # the server that started us is gone; the restart marks the run
        with factory() as s:
            run = _check_claim(s, run_id, claim)
            cancel = run.cancel_requested
        if cancel:
            _finish(factory, run_id, claim, "cancelled")
            return "cancelled"
        t0 = time.perf_counter()
        result = engine.run_day(day)
        wall = time.perf_counter() - t0
        with factory.begin() as s:  # the day's one transaction
            _own(s, run_id, claim, days_done=day - first + 1)
            store.store_day(
                s, run_id, result, _bounds_rows(engine, day), wall, engine.sa1.settings.directed
            )
    _finish(factory, run_id, claim, "succeeded")
    return "succeeded"
