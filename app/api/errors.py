"""Error bodies: ``{"detail": "field: reason", "errors": [{"field", "reason"}]}`` for every error.

FastAPI's own validation errors (422) are rewritten to the same shape, naming the field as a
dotted path inside the body, query or path; so are Starlette's (404 of an unknown path, 405
with an ``Allow`` that lists every method of the path, 413 of app/body_limit.py) and any
unexpected error (a 500 whose traceback goes to the log, never to the client). ``OPTIONS``
on a path is a 204 whose ``Allow`` lists its methods. A database that cannot be written
(SQLite locked by another process beyond the busy timeout) is a 503 with ``Retry-After``,
and so is a request that found no free connection of the pool in time.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException
from starlette.routing import Match

from app.db.session import db_reason
from app.errors import ECHO_MAX, MESSAGE_MAX, ApiError, public_reason, shorten

RETRY_AFTER_S = 5  # what a 503 asks the client to wait: a busy timeout has already passed
# errors a 422 lists, then how many more: a 400 kB list of 200000 bad items was a 37 MB 422
MAX_ERRORS = 20
log = logging.getLogger("hierctl.api")


class FieldError(BaseModel):
    field: str | None = Field(description="The input at fault, a dotted path; null: none.")
    reason: str


class ErrorBody(BaseModel):
    """The body of every error response."""

    detail: str = Field(description="'field: reason' of each error, joined by '; '.")
    errors: list[FieldError]


def public_field(parts: Sequence[Any]) -> str:
    """A dotted field path whose parts (keys of the input among them) are cut to ECHO_MAX."""
    return ".".join(shorten(str(p)) for p in parts)


def public_message(reason: str) -> str:
    """A reason cut to MESSAGE_MAX, its end kept (where a hint such as the choices is): the
    echoes that the lower layers write into their messages (sim's `unknown 'x'`, IPOPT's
    `rejects x = 'y'`) are bounded here."""
    return shorten(reason, MESSAGE_MAX, keep_end=ECHO_MAX)


def body(reason: str, field: str | None = None) -> dict[str, Any]:
    reason = public_message(reason)
    field = None if field is None else public_field(field.split("."))
    return {"detail": f"{field}: {reason}" if field else reason,
            "errors": [{"field": field, "reason": reason}]}  # fmt: skip


METHODS = ("GET", "POST", "PUT", "PATCH", "DELETE")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route serves at the request's path (Starlette's 405 names only the
    first route's), with HEAD for GET and OPTIONS: each method probed against the routes."""
    methods = {
        m
        for m in METHODS
        for route in request.app.router.routes
        if route.matches({**request.scope, "method": m})[0] is Match.FULL
    }
    if "GET" in methods:
        methods.add("HEAD")
    if methods:
        methods.add("OPTIONS")
    return sorted(methods)


def _field(loc: Sequence[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return public_field(parts) or "body"


def _error(e: dict[str, Any]) -> dict[str, str | None]:
    if e.get("type") == "json_invalid":  # loc is ("body", character offset): not a field
        where = e["loc"][1] if len(e["loc"]) > 1 else "?"
        why = (e.get("ctx") or {}).get("error", e["msg"])
        return {
            "field": "body",
            "reason": public_message(f"invalid JSON at character {where}: {why}"),
        }
    reason = public_message(str(e["msg"]).removeprefix("Value error, "))
    return {"field": _field(e["loc"]), "reason": reason}


def install(app: FastAPI) -> None:
    @app.exception_handler(ApiError)
    async def _api_error(_: Request, exc: ApiError) -> JSONResponse:
        headers = {"Retry-After": str(exc.retry_after)} if exc.retry_after else None
        return JSONResponse(body(exc.message, exc.field), exc.status, headers=headers)

    @app.exception_handler(HTTPException)
    async def _http_error(request: Request, exc: HTTPException) -> Response:
        headers = dict(exc.headers or {})
        if exc.status_code == 405:
            allow = allowed_methods(request)
            if request.method == "OPTIONS" and allow:
                return Response(status_code=204, headers={"Allow": ", ".join(allow)})
            headers["Allow"] = ", ".join(allow)
        field = "body" if exc.status_code == 413 else None
        return JSONResponse(body(str(exc.detail), field), exc.status_code, headers=headers)

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception) -> JSONResponse:
        log.error("%s %s failed", request.method, request.url.path, exc_info=exc)
        return JSONResponse(body("internal error; the server's log has the details"), 500)

    @app.exception_handler(OperationalError)
    async def _database_unavailable(_: Request, exc: OperationalError) -> JSONResponse:
        # e.g. SQLite locked by another process beyond the busy timeout: the request's
        # transaction was rolled back, nothing is half-written; the client may retry
        reason = f"the database is unavailable ({public_reason(db_reason(exc))}); retry later"
        return JSONResponse(
            {"detail": reason, "errors": [{"field": None, "reason": reason}]},
            status_code=503,
            headers={"Retry-After": str(RETRY_AFTER_S)},
        )

    @app.exception_handler(PoolTimeout)
    async def _pool_exhausted(_: Request, exc: PoolTimeout) -> JSONResponse:
        # every connection of this process's pool stayed busy for db_pool_timeout_s: the
        # request did nothing yet (it could not reach the database); the client may retry
        reason = "the server's database connections are all busy; retry later"
        log.warning("database pool exhausted: %s", str(exc).splitlines()[0])
        return JSONResponse(
            body(reason), status_code=503, headers={"Retry-After": str(RETRY_AFTER_S)}
        )

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        found = exc.errors()
        errors = [_error(e) for e in found[:MAX_ERRORS]]
        if len(found) > MAX_ERRORS:
            errors.append({"field": None, "reason": f"and {len(found) - MAX_ERRORS} more errors"})
        detail = "; ".join(f"{e['field']}: {e['reason']}" if e["field"] else str(e["reason"])
                           for e in errors)  # fmt: skip
        return JSONResponse({"detail": detail, "errors": errors}, status_code=422)
