"""Error bodies: ``{"detail": "field: reason", "errors": [{"field", "reason"}]}`` for every error.

FastAPI's own validation errors (422) are rewritten to the same shape, naming the field as a
dotted path inside the body, query or path. A database that cannot be written (SQLite locked
by another process beyond the busy timeout) is a 503 with ``Retry-After``, not a 500.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError

from app.db.session import db_reason
from app.errors import ApiError

RETRY_AFTER_S = 5  # what a 503 asks the client to wait: a busy timeout has already passed


def _field(loc: tuple | list) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return ".".join(parts) or "body"


def _error(e: dict) -> dict[str, str]:
    if e.get("type") == "json_invalid":  # loc is ("body", character offset): not a field
        where = e["loc"][1] if len(e["loc"]) > 1 else "?"
        why = (e.get("ctx") or {}).get("error", e["msg"])
        return {"field": "body", "reason": f"invalid JSON at character {where}: {why}"}
    return {"field": _field(e["loc"]), "reason": str(e["msg"]).removeprefix("Value error, ")}


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        errors = [{"field": exc.field, "reason": exc.message}]
        return JSONResponse({"detail": exc.detail, "errors": errors}, status_code=exc.status)

    @app.exception_handler(OperationalError)
    async def _database_unavailable(_: Request, exc: OperationalError) -> JSONResponse:
        # e.g. SQLite locked by another process beyond the busy timeout: the request's
        # transaction was rolled back, nothing is half-written; the client may retry
        reason = f"the database is unavailable ({db_reason(exc)}); retry later"
        return JSONResponse(
            {"detail": reason, "errors": [{"field": None, "reason": reason}]},
            status_code=503,
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [_error(e) for e in exc.errors()]
        detail = "; ".join(f"{e['field']}: {e['reason']}" for e in errors)
        return JSONResponse({"detail": detail, "errors": errors}, status_code=422)
