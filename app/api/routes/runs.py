"""/runs: create (202 + Location), list, get, cancel, extend, resume, delete."""

from __future__ import annotations

import logging
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Response
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from app import idempotency
from app import runs as ops
from app.api.deps import PathInt, get_db, get_settings, get_supervisor
from app.db.models import DB_INT_MAX
from app.execution.lifecycle import request_cancel
from app.execution.supervisor import Supervisor
from app.schemas.runs import RunCreate, RunExtend, RunOut, RunPage
from app.settings import Settings
from app.status import RunStatus

router = APIRouter(prefix="/runs", tags=["runs"])
log = logging.getLogger("hierctl.api")

Db = Annotated[Session, Depends(get_db)]
Cfg = Annotated[Settings, Depends(get_settings)]
Super = Annotated[Supervisor, Depends(get_supervisor)]


def _accepted(response: Response, run_id: int) -> None:
    response.headers["Location"] = f"/api/v1/runs/{run_id}"


IdempotencyKey = Annotated[
    str | None,
    Header(
        alias=idempotency.HEADER,
        description="A key of the client's choice (e.g. a UUID): a retry with the same key "
        "and body returns the run the first request created instead of a second run.",
    ),
]
_CREATE = "POST /runs"


@router.post("", status_code=202, response_model=RunOut, summary="Launch a run")
def create_run(
    body: RunCreate,
    response: Response,
    db: Db,
    settings: Cfg,
    supervisor: Super,
    idempotency_key: IdempotencyKey = None,
) -> RunOut:
    """Store the run (queued) and hand it to a worker; poll ``Location`` for its progress.
    With ``Idempotency-Key``, a retry of the same request answers the same run."""
    keyed = idempotency.keyed(_CREATE, idempotency_key, body)
    if keyed is not None and (done := keyed.prior(db)):
        return _replayed(done, response, db)
    run = ops.create_run(db, body, settings)
    if keyed is not None:
        keyed.remember(db, run_id=run.id, status=202)
    if done := idempotency.commit(db, keyed):  # a racing request with the key came first
        return _replayed(done, response, db)
    # the run is stored: from here nothing may turn the answer into an error (a 503 here
    # would tell the client that nothing was created), and nothing needs the database
    _submit_soon(supervisor, run.id)
    _accepted(response, run.id)
    return ops.run_out(run, (0, None))  # a new run: no day stored yet


def _submit_soon(supervisor: Supervisor, run_id: int) -> None:
    """Hand the queued run to the cluster now; if that cannot read the database (its pool
    exhausted, the database away), the supervisor's next tick submits it."""
    try:
        supervisor.submit_queued(run_id)
    except SQLAlchemyError as e:
        log.warning("run %s: queued; submitted at the supervisor's next tick (%s)", run_id, e)


def _replayed(done: idempotency.Prior, response: Response, db: Session) -> RunOut:
    assert done.run_id is not None  # a key of POST /runs names its run
    response.status_code = done.status
    _accepted(response, done.run_id)
    return ops.run_out(ops.get_run(db, done.run_id))


@router.get("", response_model=RunPage, summary="List runs, newest first")
def list_runs(
    db: Db,
    settings: Cfg,
    status: RunStatus | None = None,
    limit: Annotated[int, Query(ge=1, le=DB_INT_MAX)] = 50,
    offset: Annotated[int, Query(ge=0, le=DB_INT_MAX)] = 0,
) -> RunPage:
    limit = min(limit, settings.page_size_max)
    rows, total = ops.list_runs(db, status, limit, offset)
    out = ops.outcomes(db, [r.id for r in rows])
    items = [ops.run_out(r, out.get(r.id, (0, None))) for r in rows]
    return RunPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{run_id}", response_model=RunOut, summary="A run: status, progress, timestamps")
def get_run(run_id: PathInt, db: Db) -> RunOut:
    return ops.run_out(ops.get_run(db, run_id))


@router.post("/{run_id}/cancel", status_code=202, response_model=RunOut, summary="Cancel a run")
def cancel_run(run_id: PathInt, db: Db) -> RunOut:
    """A queued run stops at once; a running one after the day in progress."""
    request_cancel(db, run_id)  # 404 for an unknown run, 409 for a stopped one
    db.commit()
    return ops.run_out(ops.get_run(db, run_id))


@router.post("/{run_id}/extend", status_code=202, response_model=RunOut, summary="Add days")
def extend_run(
    run_id: PathInt, body: RunExtend, response: Response, db: Db, settings: Cfg, supervisor: Super
) -> RunOut:
    """Run ``days`` more days after the last one, learning on from the stored history."""
    run = ops.get_run(db, run_id)
    ops.extend_run(db, run, body.days, settings)
    db.commit()
    supervisor.submit_queued(run_id)
    _accepted(response, run_id)
    return ops.run_out(ops.get_run(db, run_id))


@router.post("/{run_id}/resume", status_code=202, response_model=RunOut, summary="Resume a run")
def resume_run(run_id: PathInt, response: Response, db: Db, supervisor: Super) -> RunOut:
    """Go on from the last stored day of an interrupted, cancelled or failed run."""
    run = ops.get_run(db, run_id)
    ops.resume_run(db, run)
    db.commit()
    supervisor.submit_queued(run_id)
    _accepted(response, run_id)
    return ops.run_out(ops.get_run(db, run_id))


@router.delete("/{run_id}", status_code=204, summary="Delete a run and its history")
def delete_run(run_id: PathInt, db: Db) -> Response:
    ops.delete_run(db, run_id)
    db.commit()
    return Response(status_code=204)
