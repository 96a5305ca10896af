"""The database's identity (migration 0009): which database a connection reached.

The server hands its run tasks the database URL and this id; a URL can reach another
database from a worker's host (``localhost`` there is another server, a relative SQLite path
is another file), and such a task would write a run's history where the server never looks.
:func:`check` makes the task refuse instead, before it writes anything.
"""

from __future__ import annotations

from sqlalchemy import Engine, select
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError

from app.db.models import DatabaseIdentityRow


class WrongDatabase(RuntimeError):
    """The task's connection reached a database other than the server's."""


def read_id(engine: Engine) -> str | None:
    """The id of the database ``engine`` reaches; None if it has none (not migrated to 0009,
    or not a hierctl database at all)."""
    try:
        with engine.connect() as conn:
            return conn.scalar(select(DatabaseIdentityRow.id))
    except DBAPIError:  # no such table
        return None


def check(engine: Engine, expected: str) -> None:
    """Raise :class:`WrongDatabase` unless ``engine`` reaches the database ``expected``."""
    found = read_id(engine)
    if found == expected:
        return
    url = make_url(str(engine.url)).render_as_string(hide_password=True)
    what = f"a database of id {found}" if found else "a database without hierctl's identity"
    raise WrongDatabase(
        f"this worker's connection to {url} reaches {what}, not the server's ({expected}): "
        "the URL means another database on the worker's host (localhost, a relative "
        "SQLite path?); nothing was written. Give the workers a URL that reaches the "
        "server's database"
    )
