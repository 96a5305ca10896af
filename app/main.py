"""The FastAPI application: routes under /api/v1, OpenAPI at /docs.

On start it upgrades the database (Alembic), marks runs a dead server left queued or running
as interrupted, and starts the embedded worker pool; on shutdown it stops the pool and marks
what was still active as interrupted, so every run can be resumed from its last stored day.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from app import dashboard
from app.api import errors
from app.api.routes import days, edges, events, findings, plan, presets, runs, traces, world
from app.db.migrate import upgrade
from app.db.session import make_engine, make_session_factory
from app.executor import RunExecutor
from app.runs import mark_interrupted
from app.settings import Settings

API_PREFIX = "/api/v1"
log = logging.getLogger("hierctl.api")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    url = settings.url()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if settings.startup_tasks:
            upgrade(url)
        db = make_engine(url, settings.sqlite_busy_timeout_ms)
        app.state.session_factory = make_session_factory(db)
        if settings.startup_tasks:
            with app.state.session_factory.begin() as s:
                ids = mark_interrupted(s)
            if ids:
                log.warning("runs %s were left active by a stopped server: interrupted", ids)
        app.state.executor = RunExecutor(
            url,
            settings.run_workers,
            settings.sqlite_busy_timeout_ms,
            nice=settings.run_worker_nice,
            day_timeout_s=settings.day_timeout_s,
        )
        app.state.executor.start()
        try:
            yield
        finally:
            app.state.executor.shutdown()
            with app.state.session_factory.begin() as s:
                mark_interrupted(s, only=app.state.executor.submitted)
            db.dispose()

    app = FastAPI(
        title="hierctl",
        version="0.1.0",
        summary="Learning hierarchical control of energy-constrained fleets, as a service.",
        description=(
            "Launch runs of the two-level hierarchy (Level 1 plans routes and charging from "
            "learned time/energy bounds, Level 0 drives each vehicle with a learning MPC), "
            "follow them, and fetch plans, SOC traces and learned bounds. Every day's "
            "history is stored, so learning continues across days and runs."
        ),
        lifespan=lifespan,
        docs_url="/docs",
        openapi_url="/openapi.json",
    )
    app.state.settings = settings
    errors.install(app)
    for r in (runs, world, days, traces, edges, events, plan, presets, findings):
        app.include_router(r.router, prefix=API_PREFIX)
    dashboard.mount(app)  # the page at / (app/dashboard)

    @app.get("/healthz", tags=["health"], summary="Liveness")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    return app
