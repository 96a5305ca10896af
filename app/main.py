"""The FastAPI application: routes under /api/v1, OpenAPI at /docs.

On start it opens the service of its settings (app/bootstrap.py): upgrades the database
(Alembic), connects to the Dask scheduler of ``settings.scheduler`` or starts an embedded
``LocalCluster``, and starts the run supervisor (app/execution/supervisor.py), which adopts the runs
of the database: queued runs start, runs whose worker was lost resume. On shutdown an
embedded cluster stops with the server and its runs become interrupted (resumable); with an
external scheduler they run on, and a server started later shows their progress.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import ExitStack, asynccontextmanager

from fastapi import FastAPI, Response
from fastapi.responses import PlainTextResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.concurrency import run_in_threadpool
from starlette.middleware.gzip import GZipMiddleware

from app import dashboard
from app.admission import WriteAdmission, WriteLine
from app.api import errors, openapi
from app.api.routes import (
    days,
    edges,
    events,
    findings,
    plan,
    presets,
    runs,
    studies,
    traces,
    world,
    worlds,
)
from app.body_limit import BodyLimit
from app.bootstrap import ServiceSettings, open_service
from app.metrics import HttpMetrics, Metrics, RouteTemplates
from app.plan_worker import PlanPool
from app.settings import Settings

API_PREFIX = "/api/v1"


def create_app(settings: Settings) -> FastAPI:
    """The application on ``settings`` as given (``hierctl serve`` builds them from its
    options; :func:`default_app` from the ``HIERCTL_*`` variables)."""

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        stack = ExitStack()
        # in a thread: distributed's synchronous API runs its own event loop, not uvicorn's
        service = await run_in_threadpool(
            stack.enter_context, open_service(ServiceSettings(settings))
        )
        app.state.session_factory = service.database.factory
        app.state.supervisor = service.supervisor
        metrics.watch_history(service.database.factory)
        try:
            app.state.plan_pool = plans = PlanPool(settings)
            await run_in_threadpool(plans.start)
            plans.stop_on_signals()  # a SIGTERM stops the plans, not only new requests
            try:
                yield
            finally:
                plans.stop_all()
        finally:
            await run_in_threadpool(stack.close)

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
    openapi.install(app)
    app.add_middleware(BodyLimit, limit=settings.max_body_bytes)
    app.state.write_line = line = WriteLine(
        settings.write_concurrency, settings.write_wait_s, errors.RETRY_AFTER_S
    )
    app.add_middleware(WriteAdmission, line=line, prefix=API_PREFIX)
    app.state.metrics = metrics = Metrics(line)
    routers = (runs, world, worlds, days, traces, edges, events, plan, presets, findings, studies)
    for r in routers:
        app.include_router(r.router, prefix=API_PREFIX)
    dashboard.mount(app)  # the page at / (app/dashboard)
    app.add_middleware(GZipMiddleware, minimum_size=1024)  # JSON (traces, days) ~5-10× smaller
    # outermost: every answer is counted, by the template of its route
    templates = RouteTemplates(lambda: app.openapi()["paths"])
    app.add_middleware(HttpMetrics, metrics=metrics, templates=templates)

    @app.get("/healthz", tags=["health"], summary="Liveness")
    def healthz() -> dict[str, str]:
        return {"status": "ok"}

    @app.get(
        "/metrics",
        tags=["health"],
        summary="Metrics in Prometheus's text format",
        response_class=PlainTextResponse,
    )
    def metrics_text() -> Response:
        """Runs by status, day durations, state changes, HTTP latency (app/metrics.py)."""
        return Response(generate_latest(metrics.registry), media_type=CONTENT_TYPE_LATEST)

    return app


def default_app() -> FastAPI:
    """The application on the settings of the ``HIERCTL_*`` variables
    (``uvicorn app.main:default_app --factory``, or ``uvicorn app.main:app``)."""
    return create_app(Settings())


def __getattr__(name: str) -> FastAPI:
    """``app.main:app``, built when first asked for (importing the module reads nothing)."""
    if name == "app":
        return default_app()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
