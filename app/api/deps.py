"""FastAPI dependencies: the one database session per request, settings, the run supervisor."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Path, Request
from sqlalchemy.orm import Session

from app.db.models import DB_INT_MAX
from app.execution.supervisor import Supervisor
from app.settings import Settings

# Ids and indices in paths: ≥ 0 and within what the database can hold (a larger one cannot
# exist, and binding it would fail in the driver instead of giving a 404)
PathInt = Annotated[int, Path(ge=0, le=DB_INT_MAX)]


def get_db(request: Request) -> Iterator[Session]:
    """One session per request, closed after the response."""
    with request.app.state.session_factory() as session:
        yield session


def get_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings  # set by app.main.create_app
    return settings


def get_supervisor(request: Request) -> Supervisor:
    supervisor: Supervisor = request.app.state.supervisor  # set by the lifespan
    return supervisor
