"""A run's learning history from the database: what a resumed or continued run restores.

SA1 gets back every stored edge sample; Level 0 replays each stored traversal (SA0's α̂ and
DM0's safe sets), so a run resumed on another worker plans and drives as if never stopped.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from sqlalchemy.orm import Session

from app.db import store
from app.db.models import EdgeObservationRow, RunRow, TraceRow
from controllers.frame import EdgeFrame
from controllers.safe_set import SafeSet, StoredTrajectory
from sim.config import RunConfig
from sim.engine import Engine
from sim.results import EdgeDayBounds, EdgeLearning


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
    v = cols["v"][idx]  # a copy (fancy indexing): the row is also the next edge's start
    if t["arrived"] and t.get("arrival_speed") is not None:
        v[-1] = t["arrival_speed"]  # the trace shows the vehicle at rest at the node
    agent.sa0.update(edge, v, cols["soc"][idx])
    if not t["arrived"]:
        return  # DM0 keeps only trajectories that reached the node
    pos = engine.world.positions
    frame = EdgeFrame(
        (float(pos[edge[0], 0]), float(pos[edge[0], 1])),
        (float(pos[edge[1], 0]), float(pos[edge[1], 1])),
    )
    states = np.column_stack([cols["z"][idx], cols["y"][idx], cols["theta"][idx], v,
                              cols["soc"][idx]])  # fmt: skip
    inputs = np.column_stack([cols["a"][idx[:-1]], cols["delta"][idx[:-1]]])
    ss = agent.dm0.safe_sets.setdefault(edge, SafeSet(agent.settings.ss_memory))
    ss.length = frame.length
    ss.add(StoredTrajectory(frame.to_edge(states), inputs))


def _stranded(cols: dict[str, np.ndarray], row: int) -> bool:
    return row < len(cols["soc"]) and float(cols["soc"][row]) <= 0.0


def day_bounds(engine: Engine, day: int) -> list[tuple[int, int, EdgeDayBounds]]:
    return [
        (rec.i, rec.j, rec.bounds[-1])
        for rec in engine.edges.values()
        if rec.bounds and rec.bounds[-1].day == day
    ]


def start_bounds(engine: Engine, day: int) -> list[tuple[int, int, EdgeDayBounds]]:
    """m̂1 before the first day (day = first_day − 1) on every edge with history."""
    m = engine.sa1.model()
    return [(r.i, r.j, EdgeDayBounds.of_edge(day, m, r.i, r.j)) for r in engine.edges.values()]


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
