"""`hierctl db`: the history database's schema (Alembic)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

import typer

db_cli = typer.Typer(help="The history database (schema owned by Alembic).", no_args_is_help=True)

UrlOption = Annotated[
    str | None,
    typer.Option(help="SQLAlchemy URL (default: HIERCTL_DATABASE_URL or SQLite in the data dir)."),
]


def _url(database_url: str | None) -> str:
    from app.settings import Settings

    return database_url or Settings().url()


@contextmanager
def _clear_errors(url: str) -> Iterator[None]:
    """A bad URL, an unreachable database or an unknown revision: a message, not a traceback."""
    from alembic.util.exc import CommandError
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError

    try:
        yield
    except (ArgumentError, NoSuchModuleError) as e:
        raise typer.BadParameter(f"not a usable SQLAlchemy URL {url!r}: {e}") from None
    except ImportError as e:
        raise typer.BadParameter(f"the database driver for {url!r} is not installed: {e}") from None
    except OperationalError as e:
        raise typer.BadParameter(f"cannot open the database {url!r}: {e.orig}") from None
    except CommandError as e:
        raise typer.BadParameter(str(e)) from None


@db_cli.command("upgrade")
def upgrade(
    revision: Annotated[str, typer.Argument(help="Target revision.")] = "head",
    database_url: UrlOption = None,
) -> None:
    """Create or migrate the schema to the latest revision."""
    from app.db.migrate import current
    from app.db.migrate import upgrade as do_upgrade

    url = _url(database_url)
    with _clear_errors(url):
        do_upgrade(url, revision)
        typer.echo(f"database at revision {current(url)}")


@db_cli.command("current")
def show_current(database_url: UrlOption = None) -> None:
    """Print the schema revision of the database."""
    from app.db.migrate import current

    url = _url(database_url)
    with _clear_errors(url):
        typer.echo(current(url) or "empty (run `hierctl db upgrade`)")
