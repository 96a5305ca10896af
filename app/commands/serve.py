"""`hierctl serve`: the REST service (uvicorn); runs execute on Dask (embedded or a cluster)."""

from __future__ import annotations

from contextlib import suppress
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer

from app.commands import checks

if TYPE_CHECKING:
    from fastapi import FastAPI

    from app.settings import Settings

LogLevel = Literal["critical", "error", "warning", "info", "debug", "trace"]  # uvicorn's


def serve(
    host: Annotated[str, typer.Option(help="Interface to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port (0: any free one).")] = 8000,
    workers: Annotated[int, typer.Option(min=1, help="Server (uvicorn) processes.")] = 1,
    run_workers: Annotated[
        int | None, typer.Option(min=1, help="Processes of the embedded Dask cluster.")
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            help="A Dask scheduler (tcp://HOST:8786) to run on instead of an embedded "
            "cluster; its workers reach the database at the server's URL."
        ),
    ] = None,
    database_url: Annotated[
        str | None, typer.Option(help="SQLAlchemy URL (default: SQLite in --data-dir).")
    ] = None,
    data_dir: Annotated[
        Path | None, typer.Option(help="Directory of the default SQLite file.")
    ] = None,
    log_level: Annotated[
        LogLevel, typer.Option(case_sensitive=False, help="uvicorn log level.")
    ] = "info",
    log_format: Annotated[
        Literal["text", "json"] | None,
        typer.Option(
            case_sensitive=False,
            help="Log lines as text or one JSON object per line (with run_id and day; "
            "default: HIERCTL_LOG_FORMAT, else text).",
        ),
    ] = None,
) -> None:
    """Start the API (OpenAPI at /docs); the database is upgraded first."""
    given = {
        "database_url": database_url,
        "data_dir": data_dir,
        "run_workers": run_workers,
        "scheduler": scheduler,
        "log_format": log_format,
    }
    options = {field: value for field, value in given.items() if value is not None}
    # settings, URL and database checked here: a bad one is a message, not a traceback from
    # inside uvicorn's start-up
    settings = checks.load_settings(options)
    url = checks.database_url(settings, options)
    from app.db.session import make_engine

    with checks.database_errors(url):
        db = make_engine(url, settings.sqlite_busy_timeout_ms)
        try:
            with db.connect():
                pass
        finally:
            db.dispose()
        if workers > 1:
            # upgrade once, here, not in each server process at the same time
            from app.db.migrate import upgrade

            upgrade(url)
            settings = settings.model_copy(update={"startup_tasks": False})
    if settings.scheduler:
        _check_scheduler(settings.scheduler, "--scheduler" if scheduler else "HIERCTL_SCHEDULER")
    cluster = None
    if workers > 1 and not settings.scheduler:
        # one embedded cluster for all server processes: each would start its own otherwise
        from app.execution.cluster import embedded_cluster

        cluster = embedded_cluster(settings.run_workers, settings.run_worker_nice)
        settings = settings.model_copy(update={"scheduler": cluster.scheduler_address})
    typer.echo(f"hierctl: http://{host}:{port}/docs  database {_safe(url)}", err=True)
    try:
        _run_uvicorn(settings, host, port, workers, log_level)
    finally:
        if cluster is not None:
            cluster.close()


@dataclass(frozen=True)
class AppFactory:
    """``create_app(settings)``, for uvicorn's ``factory``: cheap to unpickle in each server
    process, as uvicorn's health check wants (its answers start only then, and importing
    app.main takes seconds): app.main is imported when uvicorn calls the factory."""

    settings: Settings

    def __call__(self) -> FastAPI:
        from app.main import create_app

        return create_app(self.settings)


def _run_uvicorn(settings: Settings, host: str, port: int, workers: int, log_level: str) -> None:
    """uvicorn with every server process on ``settings`` as built here: the app is
    ``create_app(settings)``, pickled into each process when there are several
    (``uvicorn.run`` takes only an import string then, whose processes would read their
    settings anew from the environment)."""
    import uvicorn
    from uvicorn.supervisors import Multiprocess

    options: dict[str, Any] = {
        "factory": True,
        "host": host,
        "port": port,
        "log_level": log_level,
        # then requests still in progress are cancelled (a plan's process is killed);
        # uvicorn declares an int but passes it to asyncio.timeout, which takes seconds
        # as a float (uvicorn/server.py): a fractional grace is honoured as given
        "timeout_graceful_shutdown": settings.shutdown_grace_s,
    }
    if settings.log_format == "json":
        from app.logs import uvicorn_log_config

        options["log_config"] = uvicorn_log_config(log_level)
    app = AppFactory(settings)
    if workers == 1:
        uvicorn.run(app, **options)
        return
    config = uvicorn.Config(app, workers=workers, **options)
    with suppress(KeyboardInterrupt):  # as uvicorn.run does with several processes
        Multiprocess(config, sockets=[config.bind_socket()]).run()


def _check_scheduler(address: str, option: str) -> None:
    """A scheduler that cannot be reached is a usage error now, not a server without workers."""
    from distributed import Client

    try:
        Client(address, timeout="10s").close()
    except (OSError, TimeoutError, ValueError) as e:
        raise checks.bad(option, f"cannot reach the Dask scheduler at {address}: {e}") from None


def _safe(url: str) -> str:
    """The URL without a password (for the log line)."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
