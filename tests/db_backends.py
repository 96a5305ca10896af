"""Both stores for the tests: a fresh SQLite file, or a fresh database on a real PostgreSQL.

``db_url`` (per test) and ``module_db_url`` (per module) are parametrised over
:data:`BACKENDS`; tests and fixtures that need their own database per parameter combination
use :func:`fresh_database`. PostgreSQL comes from ``HIERCTL_TEST_POSTGRES_URL``, a
maintenance URL of a role that may CREATE DATABASE (``eval "$(tests/postgres.sh start)"``
starts a throw-away cluster and exports it; ``.ci/run`` does). Without it the PostgreSQL
cases skip, unless ``HIERCTL_REQUIRE_POSTGRES=1`` (CI): then they fail, so a CI machine
that lost its PostgreSQL cannot pass by skipping.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from sqlalchemy.pool import NullPool

BACKENDS = ["sqlite", "postgresql"]
POSTGRES_URL_ENV = "HIERCTL_TEST_POSTGRES_URL"
REQUIRE_ENV = "HIERCTL_REQUIRE_POSTGRES"


def postgres_maintenance_url() -> str:
    """The maintenance URL, or skip (fail when PostgreSQL is required) saying how to get one."""
    url = os.environ.get(POSTGRES_URL_ENV)
    if url:
        return url
    reason = (
        f"PostgreSQL tests need {POSTGRES_URL_ENV} (a role that may CREATE DATABASE); "
        'start a throw-away cluster with: eval "$(tests/postgres.sh start)"'
    )
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(f"{REQUIRE_ENV}=1 but {reason}", pytrace=False)
    pytest.skip(reason)


@contextmanager
def fresh_database(backend: str, tmp_dir: Path) -> Iterator[str]:
    """The URL of an empty database of ``backend``, removed afterwards.

    PostgreSQL: a uniquely named database created through the maintenance URL; on the way
    out its leftover connections (a server or worker the test left running) are terminated
    so that DROP DATABASE cannot fail or wait.
    """
    if backend == "sqlite":
        yield f"sqlite:///{tmp_dir / 'hierctl-test.db'}"
        return
    assert backend == "postgresql", backend
    maintenance = postgres_maintenance_url()
    name = f"hierctl_test_{uuid.uuid4().hex[:16]}"
    admin = create_engine(maintenance, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    try:
        with admin.connect() as conn:
            conn.exec_driver_sql(f'CREATE DATABASE "{name}"')
        try:
            yield make_url(maintenance).set(database=name).render_as_string(hide_password=False)
        finally:
            with admin.connect() as conn:
                conn.execute(
                    text(
                        # our own sessions only: an autovacuum worker on the database runs
                        # as the superuser, which this role may not terminate (CI saw it);
                        # DROP DATABASE stops autovacuum itself
                        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                        "WHERE datname = :name AND pid <> pg_backend_pid() "
                        "AND usename = current_user"
                    ),
                    {"name": name},
                )
                conn.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}"')
    finally:
        admin.dispose()


@pytest.fixture(params=BACKENDS)
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database per test, SQLite and PostgreSQL (not migrated)."""
    with fresh_database(request.param, tmp_path) as url:
        yield url


@pytest.fixture(scope="module", params=BACKENDS)
def module_db_url(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[str]:
    """An empty database per module and backend, for module-scoped fixtures."""
    with fresh_database(request.param, tmp_path_factory.mktemp("db")) as url:
        yield url


def backend_of(url: str) -> str:
    """``sqlite`` or ``postgresql`` (the dialect, without the driver)."""
    return make_url(url).get_backend_name()
