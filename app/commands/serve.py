"""`hierctl serve`: the REST service (uvicorn) with its embedded run workers."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Literal

import typer

from app.commands import checks

LogLevel = Literal["critical", "error", "warning", "info", "debug", "trace"]  # uvicorn's


def serve(
    host: Annotated[str, typer.Option(help="Interface to bind.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port (0: any free one).")] = 8000,
    workers: Annotated[int, typer.Option(min=1, help="Server (uvicorn) processes.")] = 1,
    run_workers: Annotated[
        int | None, typer.Option(min=1, help="Worker processes executing runs, per server.")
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
) -> None:
    """Start the API (OpenAPI at /docs); the database is upgraded first."""
    # the options become HIERCTL_* variables so that every server process reads the same
    given = {"database_url": database_url, "data_dir": data_dir, "run_workers": run_workers}
    for field, value in given.items():
        if value is not None:
            os.environ[f"HIERCTL_{field.upper()}"] = str(value)
    options = {field for field, value in given.items() if value is not None}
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
            # upgrade and recover once, here, not in each server process (they would mark
            # each other's fresh runs interrupted)
            from app.db.migrate import upgrade
            from app.db.session import make_session_factory
            from app.runs import mark_interrupted

            upgrade(url)
            db = make_engine(url, settings.sqlite_busy_timeout_ms)
            with make_session_factory(db).begin() as s:
                mark_interrupted(s)
            db.dispose()
            os.environ["HIERCTL_STARTUP_TASKS"] = "0"
    import uvicorn

    typer.echo(f"hierctl: http://{host}:{port}/docs  database {_safe(url)}", err=True)
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=host,
        port=port,
        workers=workers,
        log_level=log_level,
    )


def _safe(url: str) -> str:
    """The URL without a password (for the log line)."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
