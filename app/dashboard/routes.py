"""Serve the dashboard page, its static assets and plotly.js from the installed plotly package.

The page is plain HTML + ES modules (``static/dashboard.js`` and ``static/js/``, no build step)
that talk to ``/api/v1`` only; nothing here reads the database. plotly.min.js ships in the
plotly wheel's package data, so the dashboard needs no front-end build or vendored copy; it is
served gzip-compressed (≈ 4.8 MB → 1.4 MB) under a versioned URL that browsers may cache for
good.
"""

from __future__ import annotations

import gzip
import os
from functools import cache
from pathlib import Path

import plotly
from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import FileResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.types import Scope

STATIC = Path(__file__).with_name("static")
PLOTLY_JS = Path(plotly.__file__).with_name("package_data") / "plotly.min.js"
PLOTLY_URL = f"/dashboard/vendor/plotly-{plotly.__version__}.min.js"

router = APIRouter(include_in_schema=False)


def _preloads() -> str:
    """A ``modulepreload`` link per ES module under ``static/js/``: the browser fetches them
    beside the entry instead of one level of imports after another."""
    return "\n  ".join(
        f'<link rel="modulepreload" href="/dashboard/static/{p.relative_to(STATIC).as_posix()}">'
        for p in sorted((STATIC / "js").rglob("*.js"))
    )


def _index() -> str:  # read per request (a few kB): edits show without a restart
    page = (STATIC / "index.html").read_text()
    return page.replace("{{PLOTLY_URL}}", PLOTLY_URL).replace("{{MODULE_PRELOADS}}", _preloads())


@cache
def _plotly_gz() -> bytes:
    return gzip.compress(PLOTLY_JS.read_bytes(), compresslevel=6)


@router.get("/")
def index() -> Response:
    return Response(_index(), media_type="text/html", headers={"Cache-Control": "no-cache"})


@router.get(PLOTLY_URL)
def plotly_js(request: Request) -> Response:
    headers = {"Cache-Control": "public, max-age=31536000, immutable"}
    if "gzip" in request.headers.get("accept-encoding", ""):
        headers["Content-Encoding"] = "gzip"
        headers["Vary"] = "Accept-Encoding"
        return Response(_plotly_gz(), media_type="text/javascript", headers=headers)
    return FileResponse(PLOTLY_JS, media_type="text/javascript", headers=headers)


class _Static(StaticFiles):
    """The page's assets. A module script runs only if it is served with a JavaScript type,
    and ``mimetypes`` reads the host's tables (a Windows registry may map ``.js`` to
    ``text/plain``): ``.js`` goes out as ``text/javascript`` whatever the host says."""

    def file_response(
        self,
        full_path: str | os.PathLike[str],
        stat_result: os.stat_result,
        scope: Scope,
        status_code: int = 200,
    ) -> Response:
        response = super().file_response(full_path, stat_result, scope, status_code)
        if isinstance(response, FileResponse) and os.fspath(full_path).endswith(".js"):
            response.headers["content-type"] = "text/javascript; charset=utf-8"
        return response


def mount(app: FastAPI) -> None:
    """Add the page at ``/`` and its assets under ``/dashboard/`` to the service's app."""
    app.include_router(router)
    app.mount("/dashboard/static", _Static(directory=STATIC), name="dashboard-static")
