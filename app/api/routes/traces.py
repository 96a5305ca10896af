"""/runs/{id}/days/{day}/vehicles/{v}/trace: planned and executed state over time (JSON, CSV)."""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app import runs as ops
from app.api.deps import PathInt, get_db
from app.db.models import DB_INT_MAX, PlanRow, TraceRow
from app.db.store import TRACE_FIELDS, unpack_trace
from app.errors import InvalidInput, NotFound, shorten
from app.schemas.traces import Pi1, TraceOut
from sim.results import Array, plain

router = APIRouter(prefix="/runs", tags=["traces"])


def _fields(spec: str | None) -> list[str]:
    if not spec:
        return list(TRACE_FIELDS)
    names = [f.strip() for f in spec.split(",") if f.strip()]
    bad = [f for f in names if f not in TRACE_FIELDS]
    if bad:
        unknown = shorten(str(bad))  # the query string's own, up to h11's 16 kB
        raise InvalidInput(f"unknown {unknown}; choose from {', '.join(TRACE_FIELDS)}", "fields")
    return names if "t" in names else ["t", *names]


def _rows(n: int, every: int) -> np.ndarray:
    """Every ``every``-th row, and always the last one (the end of the day)."""
    idx = np.arange(0, n, every)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _col(a: np.ndarray) -> list[Any]:
    column: list[Any] = plain(a, Array)
    return column


@router.get(
    "/{run_id}/days/{day}/vehicles/{vehicle}/trace",
    summary="Trace of one vehicle on one day",
    response_class=Response,
    responses={200: {"model": TraceOut, "content": {"text/csv": {}}}},
)
def get_trace(
    run_id: PathInt,
    day: PathInt,
    vehicle: PathInt,
    request: Request,
    db: Annotated[Session, Depends(get_db)],
    fields: Annotated[
        str | None, Query(description=f"Comma-separated subset of {', '.join(TRACE_FIELDS)}.")
    ] = None,
    every: Annotated[
        int | None, Query(ge=1, le=DB_INT_MAX, description="Keep every n-th step.")
    ] = None,
    max_points: Annotated[
        int | None,
        Query(
            ge=2,
            le=1_000_000,
            description="Downsample to at most this many rows, evenly spaced, first and last kept "
            "(ignored with `every`).",
        ),
    ] = None,
    format: Annotated[Literal["json", "csv"] | None, Query(description="Default: JSON.")] = None,
) -> Response:
    """Executed state per control step (t, z, y, θ, v, soc, a, δ, edge, π0's arrival forecast)
    and the plan: π1's stops (k_ref, SOC_ref) and π0 per traversal (time, SOC)."""
    ops.get_run(db, run_id)
    names = _fields(fields)
    row = db.scalar(
        select(TraceRow).where(
            TraceRow.run_id == run_id, TraceRow.day == day, TraceRow.vehicle == vehicle
        )
    )
    if row is None:
        raise NotFound(f"run {run_id} has no stored trace of vehicle {vehicle} on day {day}")
    if row.data is None:
        raise NotFound(f"run {run_id} was run with record_traces off")
    cols = unpack_trace(row.data)
    n = len(cols["t"])
    # the stride of π0's rows, and of the executed rows (with max_points: rounded up)
    step = every or (max(1, math.ceil(n / max_points)) if max_points else 1)
    if max_points and not every:
        # at most max_points rows, evenly spaced in steps, the first and the last kept
        idx = np.unique(np.linspace(0, n - 1, min(n, max_points)).round().astype(int))
    else:
        idx = _rows(n, step)
    want_csv = format == "csv" or (
        format is None and "text/csv" in request.headers.get("accept", "")
    )
    if want_csv:
        buf = io.StringIO()
        w = csv.writer(buf)
        w.writerow(names)
        data = [cols[f][idx] for f in names]
        for r in zip(*data, strict=True):
            w.writerow([_csv(x) for x in r])
        name = f"run{run_id}-day{day}-vehicle{vehicle}.csv"
        return Response(
            buf.getvalue(),
            media_type="text/csv",
            headers={"Content-Disposition": f'inline; filename="{name}"'},
        )
    plans = db.scalars(
        select(PlanRow)
        .where(PlanRow.run_id == run_id, PlanRow.day == day, PlanRow.vehicle == vehicle)
        .options(selectinload(PlanRow.stops))
        .order_by(PlanRow.seq)
    )
    pi1 = [Pi1.model_validate(p).model_dump() for p in plans]
    pi0 = []
    traversals = []
    for t in row.traversals:
        pt = np.asarray(t["plan_t"], dtype=float) + t["depart_time"]
        k = _rows(len(pt), step)
        pi0.append(
            {
                "from_node": t["from_node"],
                "to_node": t["to_node"],
                "t": _col(pt[k]),
                "soc": [t["plan_soc"][i] for i in k.tolist()],
            }
        )
        traversals.append({k2: v for k2, v in t.items() if k2 not in ("plan_t", "plan_soc")})
    body = {
        "run_id": run_id,
        "day": day,
        "vehicle": vehicle,
        "n_steps": n,
        "every": None if max_points and not every else step,  # max_points rows: not a stride
        "executed": {f: _col(cols[f][idx]) for f in names},
        "planned": {"pi1": pi1, "pi0": pi0},
        "traversals": traversals,
    }
    return Response(json.dumps(body, separators=(",", ":")), media_type="application/json")


def _csv(x: Any) -> Any:
    if isinstance(x, float | np.floating):
        return "" if not math.isfinite(x) else repr(float(x))
    return int(x)
