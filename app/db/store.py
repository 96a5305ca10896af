"""Writing a finished day and reading the learning history back.

``store_day`` adds every row of one engine day (summary, vehicles, plans and stops, traces,
edge observations, bounds, events) to a session; the caller commits it as ONE transaction, so
a crash loses at most the day in progress. It only takes the engine's plain-data results.

A row's values are its record's fields (``sim.results``) that are its columns, by name
(:func:`values`): the record declares each field once, the model (``app/db/models.py``) its
column, and ``tests/app/test_results_parity.py`` checks the two name the same fields.
"""

from __future__ import annotations

import dataclasses
import io
from collections.abc import Iterable
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.db.models import (
    Base,
    DayRow,
    EdgeBoundRow,
    EdgeObservationRow,
    EventRow,
    PlanRow,
    PlanStopRow,
    TraceRow,
    VehicleDayRow,
)
from planners.sa1 import edge_key
from sim.results import (
    DayResult,
    EdgeDayBounds,
    Trace,
    Traversal,
    VehicleDay,
    fields_of,
    plain,
    totals_of,
)

TRACE_FIELDS = tuple(f.name for f in dataclasses.fields(Trace))  # the stored columns


def columns(row: type[Base]) -> set[str]:
    """The column names of a table's model."""
    return set(row.__table__.columns.keys())


def values(record: Any, row: type[Base]) -> dict[str, Any]:
    """The fields of ``record`` (and its totals) that are columns of ``row``, as JSON data.

    Through :func:`sim.results.plain`, as the JSON columns: a NaN float is stored as null.
    """
    tp: type = type(record)
    stored = columns(row)
    out: dict[str, Any] = plain(record, include=fields_of(tp).keys() & stored)
    for name, total in totals_of(tp).items():
        if name in stored:
            out[name] = plain(getattr(record, name), total)
    return out


def pack_trace(trace: Trace) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **{f: getattr(trace, f) for f in TRACE_FIELDS})
    return buf.getvalue()


def unpack_trace(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data)) as z:
        return {f: z[f] for f in z.files}


def observations_of_day(result: DayResult) -> list[tuple[VehicleDay, Traversal]]:
    """ô1 of the day in the order SA1 saw them: arrived traversals by arrival time."""
    obs = [(v, tr) for v in result.vehicles for tr in v.traversals if tr.arrived]
    obs.sort(key=lambda p: (p[1].depart_time + p[1].executed_time, p[0].vehicle))
    return obs


def _events(run_id: int, result: DayResult) -> list[EventRow]:
    timed: list[tuple[float, int, EventRow]] = []
    for v in result.vehicles:
        for vis in v.visits[1:]:
            x = plain(vis)
            data = {"vehicle": v.vehicle, "node": x["node"], "t": x["time"]}
            data |= {k: x[k] for k in ("soc", "planned_soc", "planned_time")}
            timed.append(
                (vis.time, 0, EventRow(run_id=run_id, kind="arrival", day=result.day, data=data))
            )
        for seq, p in enumerate(v.plans[1:], start=1):
            data = {
                "vehicle": v.vehicle,
                "seq": seq,
                "t": p.time,
                "cause": p.cause,
                "nodes": p.nodes,
            }
            timed.append(
                (p.time, 1, EventRow(run_id=run_id, kind="replan", day=result.day, data=data))
            )
        if v.failed:
            reason = "stranded" if v.stranded else "late" if v.late else "not returned"
            data = {"vehicle": v.vehicle, "t": v.end_time, "reason": reason}
            timed.append(
                (v.end_time, 2, EventRow(run_id=run_id, kind="failure", day=result.day, data=data))
            )
    timed.sort(key=lambda e: (e[0], e[1]))
    return [e for _, _, e in timed]


def day_row(
    run_id: int, result: DayResult, wall_s: float, level0: dict[str, Any] | None = None
) -> DayRow:
    return DayRow(run_id=run_id, **values(result, DayRow), wall_s=wall_s, level0=level0)


def store_day(
    session: Session,
    run_id: int,
    result: DayResult,
    bounds: Iterable[tuple[int, int, EdgeDayBounds]],
    wall_s: float,
    directed: bool = False,
    level0: dict[str, Any] | None = None,
) -> None:
    """Add every row of one finished day; ``bounds`` are (i, j, bounds) of the day's end.

    ``directed``: SA1's ``level1.directed``, how observations are keyed (:func:`edge_key`);
    ``level0``: the day's Level 0 record (:func:`sim.quality.day_quality`).
    """
    day = result.day
    session.add(day_row(run_id, result, wall_s, level0))
    for v in result.vehicles:
        session.add(VehicleDayRow(run_id=run_id, day=day, **values(v, VehicleDayRow)))
        for seq, p in enumerate(v.plans):
            row = PlanRow(run_id=run_id, day=day, vehicle=v.vehicle, seq=seq, **values(p, PlanRow))
            row.stops = [PlanStopRow(seq=k, **plain(s)) for k, s in enumerate(p.stops)]
            session.add(row)
        session.add(
            TraceRow(
                run_id=run_id,
                day=day,
                vehicle=v.vehicle,
                n_steps=0 if v.trace is None else len(v.trace.t),
                data=None if v.trace is None else pack_trace(v.trace),
                traversals=[plain(tr) for tr in v.traversals],
            )
        )
    for v, tr in observations_of_day(result):
        i, j = edge_key(tr.from_node, tr.to_node, directed)
        session.add(
            EdgeObservationRow(
                run_id=run_id,
                day=day,
                vehicle=v.vehicle,
                i=i,
                j=j,
                from_node=tr.from_node,
                to_node=tr.to_node,
                time=tr.executed_time,
                energy=tr.executed_energy,
                arrival_time=tr.depart_time + tr.executed_time,
            )
        )
    add_bounds(session, run_id, bounds)
    session.add_all(_events(run_id, result))
    session.add(
        EventRow(
            run_id=run_id,
            kind="day_finished",
            day=day,
            data={
                "day": day,
                "customers_served": result.customers_served,
                "customers_planned": result.customers_planned,
                "failures": result.failures,
                "served_per_vehicle": [v.customers_served for v in result.vehicles],
            },
        )
    )


def add_bounds(
    session: Session, run_id: int, bounds: Iterable[tuple[int, int, EdgeDayBounds]]
) -> None:
    for i, j, b in bounds:
        session.add(EdgeBoundRow(run_id=run_id, i=i, j=j, **values(b, EdgeBoundRow)))


def observations(session: Session, run_id: int) -> list[EdgeObservationRow]:
    """The run's whole learning history (inherited rows first, then by day), oldest first."""
    stmt = (
        select(EdgeObservationRow)
        .where(EdgeObservationRow.run_id == run_id)
        .order_by(EdgeObservationRow.id)
    )
    return list(session.scalars(stmt))


def traces(session: Session, run_id: int, before_day: int | None = None) -> list[TraceRow]:
    """The run's traces in the order driven (by day, then vehicle), optionally before a day."""
    stmt = select(TraceRow).where(TraceRow.run_id == run_id)
    if before_day is not None:
        stmt = stmt.where(TraceRow.day < before_day)
    return list(session.scalars(stmt.order_by(TraceRow.day, TraceRow.vehicle)))
