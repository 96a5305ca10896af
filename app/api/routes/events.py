"""/runs/{id}/events: server-sent events (run start/end, day finished, arrival, re-plan, failure).

Events are rows written by the worker in the same transaction as the day they belong to, so a
day's arrivals, re-plans and failures arrive together when the day is committed. The stream
polls the table; ``Last-Event-ID`` (or ``after``) resumes it, ``tail=N`` joins it with only
the last N stored events (a dashboard opening a long run need not replay its history), opened
by an id-only block at the join point that a reconnect resumes from; it ends
once the run has stopped and every event was sent (``follow=false``: send what is stored and
end).
"""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import StreamingResponse
from sqlalchemy import select
from starlette.concurrency import run_in_threadpool

from app import runs as ops
from app.api.deps import PathInt, get_settings
from app.db.models import DB_INT_MAX, EventRow, RunRow
from app.errors import InvalidInput, public_reason
from app.execution.lifecycle import ACTIVE
from app.settings import Settings

router = APIRouter(prefix="/runs", tags=["events"])

HEARTBEAT_S = 15.0


def _format(e: EventRow) -> str:
    data: dict[str, Any] = {
        "id": e.id,
        "kind": e.kind,
        "day": e.day,
        "created_at": e.created_at.isoformat(),
    }
    data.update(e.data)
    if "error" in data:  # a failure's reason as the run serves it: no traceback, no paths
        data["error"] = public_reason(data["error"])
    return f"id: {e.id}\nevent: {e.kind}\ndata: {json.dumps(data)}\n\n"


def _event_id(header: str | None) -> int | None:
    """A Last-Event-ID header as the id to resume after: None unless it is ASCII digits (what
    this stream sends as ids; str.isdigit() alone also passes "²", which int() refuses), and
    an id beyond any the database can hold capped there: no event is newer (int() refuses
    more than 4300 digits)."""
    if not header or not (header.isascii() and header.isdigit()):
        return None
    digits = header.lstrip("0") or "0"
    return DB_INT_MAX if len(digits) > len(str(DB_INT_MAX)) else min(int(digits), DB_INT_MAX)


@router.get(
    "/{run_id}/events",
    summary="Server-sent events of a run",
    response_class=StreamingResponse,
    responses={200: {"content": {"text/event-stream": {}}}},
)
async def events(
    run_id: PathInt,
    request: Request,
    settings: Annotated[Settings, Depends(get_settings)],
    after: Annotated[
        int, Query(ge=0, le=DB_INT_MAX, description="Send events with a larger id.")
    ] = 0,
    tail: Annotated[
        int | None,
        Query(
            ge=0,
            le=1000,
            description="Start with only the last `tail` stored events (0: only new ones); "
            "instead of `after`.",
        ),
    ] = None,
    follow: Annotated[bool, Query(description="Keep streaming while the run is active.")] = True,
    last_event_id: Annotated[str | None, Header()] = None,
) -> StreamingResponse:
    factory = request.app.state.session_factory

    def begin() -> int:
        """The id after which the stream starts (404, then 422, before the stream starts)."""
        with factory() as s:
            ops.get_run(s, run_id)
            if tail is not None and after:
                raise InvalidInput("give `after` or `tail`, not both", field="tail")
            if tail is None:
                return after
            # the newest event not sent: the (tail + 1)-th newest, none if fewer are stored
            older = s.scalar(
                select(EventRow.id)
                .where(EventRow.run_id == run_id)
                .order_by(EventRow.id.desc())
                .offset(tail)
                .limit(1)
            )
            return older or 0

    begun = await run_in_threadpool(begin)
    # a reconnecting EventSource sends Last-Event-ID: it resumes there, whatever the query
    resumed_at = _event_id(last_event_id)
    resumed = resumed_at is not None
    start = begun if resumed_at is None else resumed_at

    def fetch(last: int) -> tuple[list[EventRow], str]:
        with factory() as s:
            # status first: a run's last events commit with its final status
            status = s.scalar(select(RunRow.status).where(RunRow.id == run_id)) or "deleted"
            rows = list(
                s.scalars(
                    select(EventRow)
                    .where(EventRow.run_id == run_id, EventRow.id > last)
                    .order_by(EventRow.id)
                    .limit(1000)
                )
            )
            return rows, status

    async def stream() -> AsyncIterator[str]:
        last, idle = start, 0.0
        if tail is not None and not resumed:
            # an id-only block sets the client's last event id without dispatching an event:
            # an EventSource that reconnects before any event arrived then resumes at the
            # join point instead of applying `tail` again and skipping what came in between
            yield f"id: {start}\n\n"
        while True:
            rows, status = await run_in_threadpool(fetch, last)
            for e in rows:
                yield _format(e)
                last = e.id
            if len(rows) == 1000:
                continue
            if not follow or status not in ACTIVE:
                return
            if await request.is_disconnected():
                return
            await asyncio.sleep(settings.events_poll_s)
            idle = 0.0 if rows else idle + settings.events_poll_s
            if idle >= HEARTBEAT_S:
                idle = 0.0
                yield ": keep-alive\n\n"

    return StreamingResponse(
        stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
    )
