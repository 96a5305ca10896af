"""/studies: create (202 + Location, or 200 with the stored study), list, get, cancel,
resume, delete; the per-run table."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Query, Response
from sqlalchemy.orm import Session

from app import idempotency
from app import studies as ops
from app.api.deps import PathInt, get_db, get_settings
from app.db.models import DB_INT_MAX
from app.schemas.studies import StudyCreate, StudyOut, StudyPage
from app.settings import Settings

router = APIRouter(prefix="/studies", tags=["studies"])

Db = Annotated[Session, Depends(get_db)]
Cfg = Annotated[Settings, Depends(get_settings)]


IdempotencyKey = Annotated[
    str | None,
    Header(
        alias=idempotency.HEADER,
        description="A key of the client's choice: a retry with the same key and body "
        "answers as the first request did (its status and study).",
    ),
]
_CREATE = "POST /studies"


@router.post("", status_code=202, response_model=StudyOut, summary="Launch a study")
def create_study(
    body: StudyCreate,
    response: Response,
    db: Db,
    settings: Cfg,
    idempotency_key: IdempotencyKey = None,
) -> StudyOut:
    """Store the study and its runs (queued: the supervisor starts them). The same spec
    again (``max_fail_rate`` aside) answers 200 with the stored study; resume it to go on.
    With ``Idempotency-Key``, a retry answers exactly as the first request (202 or 200)."""
    keyed = idempotency.keyed(_CREATE, idempotency_key, body)
    if keyed is not None and (done := keyed.prior(db)):
        return _replayed(done, response, db)
    study, new = ops.create_study(db, body, settings)
    status = 202 if new else 200
    if keyed is not None:
        keyed.remember(db, study_id=study.id, status=status)
    if done := idempotency.commit(db, keyed):  # a racing request with the key came first
        return _replayed(done, response, db)
    response.headers["Location"] = f"/api/v1/studies/{study.id}"
    response.status_code = status
    return ops.study_out(db, study)


def _replayed(done: idempotency.Prior, response: Response, db: Session) -> StudyOut:
    assert done.study_id is not None  # a key of POST /studies names its study
    response.status_code = done.status
    response.headers["Location"] = f"/api/v1/studies/{done.study_id}"
    return ops.study_out(db, ops.get_study(db, done.study_id))


@router.get("", response_model=StudyPage, summary="List studies, newest first")
def list_studies(
    db: Db,
    settings: Cfg,
    limit: Annotated[int, Query(ge=1, le=DB_INT_MAX)] = 50,
    offset: Annotated[int, Query(ge=0, le=DB_INT_MAX)] = 0,
) -> StudyPage:
    """Progress only: the statistics are computed per study (GET /studies/{id})."""
    limit = min(limit, settings.page_size_max)
    rows, total = ops.list_studies(db, limit, offset)
    items = [ops.study_out(db, r, with_stats=False) for r in rows]
    return StudyPage(items=items, total=total, limit=limit, offset=offset)


@router.get("/{study_id}", response_model=StudyOut, summary="A study: progress, statistics")
def get_study(
    study_id: PathInt,
    db: Db,
    max_fail_rate: Annotated[float | None, Query(gt=0, lt=1)] = None,
) -> StudyOut:
    """The statistics over the runs that succeeded so far (``stats.complete``: all did);
    ``max_fail_rate`` overrides the study's own risk threshold for the recommendation."""
    study = ops.get_study(db, study_id)
    out = ops.study_out(db, study, with_stats=False)
    out.stats = ops.study_stats(db, study, max_fail_rate)
    return out


@router.get("/{study_id}/runs", summary="One row per cell: run, status, served, failures")
def study_runs(study_id: PathInt, db: Db) -> list[dict[str, Any]]:
    ops.get_study(db, study_id)
    return ops.study_table(db, study_id)


@router.post("/{study_id}/cancel", status_code=202, response_model=StudyOut, summary="Cancel")
def cancel_study(study_id: PathInt, db: Db) -> StudyOut:
    """Its queued runs stop at once, its running ones after the day in progress."""
    ops.get_study(db, study_id)
    ops.cancel_study(db, study_id)
    db.commit()
    return ops.study_out(db, ops.get_study(db, study_id), with_stats=False)


@router.post("/{study_id}/resume", status_code=202, response_model=StudyOut, summary="Resume")
def resume_study(study_id: PathInt, db: Db) -> StudyOut:
    """Requeue its runs that failed, were cancelled or interrupted (from their last day)."""
    ops.get_study(db, study_id)
    ops.resume_study(db, study_id)
    db.commit()
    return ops.study_out(db, ops.get_study(db, study_id), with_stats=False)


@router.delete("/{study_id}", status_code=204, summary="Delete a study and its runs")
def delete_study(study_id: PathInt, db: Db) -> Response:
    """Refused (409) while any of its runs is queued or running: cancel it first."""
    ops.delete_study(db, study_id)
    db.commit()
    return Response(status_code=204)
