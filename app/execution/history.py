"""A run's learning history from the database: what a resumed or continued run restores.

SA1 gets back every stored edge sample; Level 0 replays each stored traversal (SA0's α̂ and
DM0's safe sets), so a run resumed on another worker plans and drives as if never stopped.
What each level learns is ``sim.engine.Engine.restore``'s; this module reads the rows.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np
from sqlalchemy.orm import Session

from app.db import store
from app.db.models import EdgeObservationRow, RunRow, TraceRow
from sim.config import RunConfig
from sim.engine import DrivenTraversal, EdgeSample, Engine
from sim.results import EdgeDayBounds


def restore_history(
    engine: Engine, observations: Iterable[EdgeObservationRow], traces: Iterable[TraceRow] = ()
) -> int:
    """Feed the stored history to a fresh engine (``Engine.restore``); returns the number of
    SA1 samples.

    SA1 gets every stored ô1, in the stored order. Level 0 gets each stored traversal as
    the vehicle process handed it over at the end of the edge. The stored trace keeps the
    arrival state at rest (v = 0, where the engine saw v ≤ stop_speed); the traversal's
    record keeps that speed, which is put back.
    """
    samples = [
        EdgeSample(o.day, o.vehicle, o.from_node, o.to_node, o.time, o.energy) for o in observations
    ]
    driven = [d for tr in traces if tr.data is not None for d in _driven(tr, tr.data)]
    return engine.restore(samples, driven)


def _driven(tr: TraceRow, data: bytes) -> Iterator[DrivenTraversal]:
    """The traversals of one stored vehicle-day (its trace ``data``): per traversal, the trace
    rows of its steps (the state before each) and the row after them (its final state)."""
    cols = store.unpack_trace(data)
    n_rows = len(cols["t"])
    for t in tr.traversals:
        i0, i1 = int(t["trace_start"]), int(t["trace_end"])
        idx = np.arange(i0, min(i1 + 1, n_rows))
        if len(idx) < 2:
            continue
        v = cols["v"][idx]  # a copy (fancy indexing): the row is also the next edge's start
        if t["arrived"] and t.get("arrival_speed") is not None:
            v[-1] = t["arrival_speed"]
        states = np.column_stack([cols["z"][idx], cols["y"][idx], cols["theta"][idx], v,
                                  cols["soc"][idx]])  # fmt: skip
        inputs = np.column_stack([cols["a"][idx[:-1]], cols["delta"][idx[:-1]]])
        stranded = not t["arrived"] and float(cols["soc"][idx[-1]]) <= 0.0
        yield DrivenTraversal(
            tr.vehicle, int(t["from_node"]), int(t["to_node"]), states, inputs, stranded,
            t.get("soc_ref"),
        )  # fmt: skip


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
