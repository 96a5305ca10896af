"""The service's one bootstrap, for the server's lifespan (app/main.py) and ``hierctl study``.

:func:`open_service` takes the settings as given (the CLI builds them from its options, the
server from ``HIERCTL_*`` by default, app/settings.py) and opens, in this order, the
database (migrated if ``startup_tasks``, its engine and sessions), the Dask client (of an
embedded cluster or of ``settings.scheduler``) and the run supervisor; on leaving it closes
them in reverse: the supervisor stops (an embedded cluster's runs become ``interrupted``:
their workers stop with it), the client and its cluster close, the engine is disposed.
:func:`open_database` is the first step alone, for a command that may find nothing to run.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager, nullcontext
from dataclasses import dataclass

from distributed import Client
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from app.db import identity
from app.db.migrate import upgrade
from app.db.session import Pool, make_engine, make_session_factory
from app.execution import cluster
from app.execution.batch import ctrl_c_for_us_only
from app.execution.runner import WorkerConfig
from app.execution.supervisor import Supervisor
from app.settings import Settings

log = logging.getLogger("hierctl.service")


@dataclass(frozen=True)
class ServiceSettings:
    """What :func:`open_service` starts: the service ``settings`` and how its supervisor
    watches (every ``watch_s``; only the ``runs`` given, e.g. a study's, or every run of the
    database; ``first_tick``: one tick before :func:`open_service` returns)."""

    settings: Settings
    watch_s: float = 2.0
    runs: frozenset[int] | None = None
    first_tick: bool = False


@dataclass(frozen=True)
class Database:
    """The database in force: its URL, engine and session factory."""

    url: str
    engine: Engine
    factory: sessionmaker[Session]
    id: str | None = None  # its identity (app/db/identity.py), handed to the run tasks


@dataclass(frozen=True)
class Service:
    """An open service: its settings, database, Dask client and running supervisor."""

    settings: Settings
    database: Database
    client: Client
    supervisor: Supervisor


@contextmanager
def open_database(settings: Settings) -> Iterator[Database]:
    """The database of ``settings``, upgraded first if ``settings.startup_tasks``."""
    url = settings.url()
    if settings.startup_tasks:
        upgrade(url)
    pool = Pool(settings.db_pool_size, settings.db_max_overflow, settings.db_pool_timeout_s)
    engine = make_engine(url, settings.sqlite_busy_timeout_ms, pool)
    try:
        yield Database(url, engine, make_session_factory(engine), identity.read_id(engine))
    finally:
        engine.dispose()


@contextmanager
def open_service(config: ServiceSettings, database: Database | None = None) -> Iterator[Service]:
    """The service of ``config``, closed in reverse on leaving; on ``database`` if given
    (left open: its opener closes it), else on its own :func:`open_database`.

    Raises :class:`~app.execution.cluster.SchedulerUnreachable` if ``settings.scheduler`` cannot be
    reached within ``cluster.CONNECT_TIMEOUT``."""
    settings = config.settings
    scheduler = settings.scheduler
    with ExitStack() as stack:
        db = database or stack.enter_context(open_database(settings))
        try:  # a terminal's Ctrl-C for the command only (a no-op off the main thread)
            with nullcontext() if scheduler else ctrl_c_for_us_only():
                client = stack.enter_context(
                    cluster.connect(
                        scheduler,
                        settings.run_workers,
                        settings.run_worker_nice,
                        timeout=cluster.CONNECT_TIMEOUT,
                        json_logs=settings.log_format == "json",
                    )
                )
        except (OSError, ValueError) as e:
            if not scheduler:
                raise
            raise cluster.SchedulerUnreachable(f"no Dask scheduler at {scheduler}: {e}") from None
        supervisor = Supervisor(
            client,
            db.factory,
            WorkerConfig.of(settings, db.url, db.id),
            settings,
            watch_s=config.watch_s,
            runs=config.runs,
            scheduler=scheduler,
        )
        stack.callback(_stop, supervisor, embedded=not scheduler)
        if config.first_tick:
            supervisor.tick()
        supervisor.start()
        yield Service(settings, db, client, supervisor)


def _stop(supervisor: Supervisor, embedded: bool) -> None:
    supervisor.stop()
    if embedded:  # the embedded workers stop with us; with a scheduler the runs go on
        stopped = supervisor.interrupt_submitted()
        if stopped:
            log.warning("runs %s: interrupted by the shutdown", stopped)
