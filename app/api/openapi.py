"""The published contract: every response the server sends, in the OpenAPI document.

FastAPI documents a route's 200 and a 422 of its own shape; the errors a route can give
(app/api/errors.py renders them all as ErrorBody) are added here from what the route has:
path parameters (404), a body (400, 413, 422), a state to conflict with (409), the planner's
slots (429), the database or planner (503), and any route (500).
"""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi

from app.api.errors import ErrorBody

REASONS = {
    "400": "The body could not be read.",
    "404": "No such resource.",
    "409": "The resource's state does not allow it (e.g. a run still running).",
    "413": "The request body is over the server's limit (max_body_bytes).",
    "422": "Invalid input: each error names the field and the reason.",
    "429": "Every planner slot is busy (plan_concurrency); retry after Retry-After seconds.",
    "500": "An unexpected error; the details are in the server's log.",
    "503": "The database (or the planner) is unavailable or hit a limit; retry later.",
}
RETRY_AFTER = {"Retry-After": {"description": "Seconds to wait.", "schema": {"type": "integer"}}}
# Links from a created resource to what takes its id (clients and Schemathesis's stateful
# phase follow them); not to an event stream, which follows a run until it ends
CREATED = {"/api/v1/runs": "run_id", "/api/v1/studies": "study_id"}


def _codes(path: str, method: str, op: dict[str, Any]) -> list[str]:
    codes = ["500"]
    params = op.get("parameters", [])
    has_body = "requestBody" in op
    if any(p["in"] == "path" for p in params):
        codes.append("404")
    if params or has_body:
        codes.append("422")
    if has_body:
        codes += ["400", "413"]
    if path.startswith("/api/"):
        codes.append("503")
    if method in ("post", "delete") and (
        path.startswith("/api/v1/runs") or path.startswith("/api/v1/studies")
    ):
        codes += ["404", "409"]  # a continuation's source, a study's runs: unknown or busy
    if path == "/api/v1/findings":
        codes.append("404")  # the runs it compares, by id in the query
    if path == "/api/v1/plan":
        codes.append("429")
    return sorted(set(codes))


def install(app: FastAPI) -> None:
    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        spec = get_openapi(
            title=app.title,
            version=app.version,
            summary=app.summary,
            description=app.description,
            routes=app.routes,
        )
        schemas = spec.setdefault("components", {}).setdefault("schemas", {})
        defs = ErrorBody.model_json_schema(ref_template="#/components/schemas/{model}")
        schemas.update(defs.pop("$defs", {}))
        schemas["ErrorBody"] = defs
        for name in ("HTTPValidationError", "ValidationError"):  # not what the server sends
            schemas.pop(name, None)
        ref = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
        for path, item in spec.get("paths", {}).items():
            for method, op in item.items():
                responses = op.setdefault("responses", {})
                for code in _codes(path, method, op):
                    entry = {"description": REASONS[code], "content": ref}
                    if code in ("429", "503"):
                        entry["headers"] = RETRY_AFTER
                    responses[code] = entry
        _link(spec)
        app.openapi_schema = spec
        return spec

    app.openapi = openapi  # type: ignore[method-assign]


def _link(spec: dict[str, Any]) -> None:
    paths = spec.get("paths", {})
    for base, name in CREATED.items():
        targets = {
            f"{method}{path.removeprefix(f'{base}/{{{name}}}').replace('/', '_')}": {
                "operationId": op["operationId"],
                "parameters": {name: "$response.body#/id"},
            }
            for path, item in paths.items()
            if path.startswith(f"{base}/{{{name}}}") and not path.endswith("/events")
            for method, op in item.items()
            if [p["name"] for p in op.get("parameters", []) if p["in"] == "path"] == [name]
        }
        for code, response in paths[base]["post"]["responses"].items():
            if code.startswith("2"):
                response["links"] = targets
