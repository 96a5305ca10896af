"""`hierctl db`: the history database's schema (Alembic)."""

from __future__ import annotations

from typing import Annotated

import typer

from app.commands import checks
from app.commands.help import FlagCommand, FlagGroup

db_cli = typer.Typer(
    help="The history database (schema owned by Alembic).", no_args_is_help=True, cls=FlagGroup
)

UrlOption = Annotated[
    str | None,
    typer.Option(help="SQLAlchemy URL (default: HIERCTL_DATABASE_URL or SQLite in the data dir)."),
]


@db_cli.command("upgrade", cls=FlagCommand)
def upgrade(
    revision: Annotated[str, typer.Argument(help="Target revision.")] = "head",
    database_url: UrlOption = None,
) -> None:
    """Create or migrate the schema to the latest revision."""
    from app.db.migrate import current
    from app.db.migrate import upgrade as do_upgrade

    url = database_url or checks.database_url(checks.load_settings())
    with checks.database_errors(url):
        do_upgrade(url, revision)
        typer.echo(f"database at revision {current(url)}")


@db_cli.command("current", cls=FlagCommand)
def show_current(database_url: UrlOption = None) -> None:
    """Print the schema revision of the database (read-only: a missing one is not created)."""
    from app.db.migrate import current

    if database_url is None:
        settings = checks.load_settings()
        default = settings.data_dir / "hierctl.db"
        # settings.url() would create the data directory of the default SQLite file
        if settings.database_url is None and not default.is_file():
            raise typer.BadParameter(f"cannot open the default database: no database at {default}")
        url = settings.url()
    else:
        url = database_url
    with checks.database_errors(url):
        path = checks.sqlite_file(url)
        if path is not None and not path.is_file():  # connecting would create an empty file
            raise typer.BadParameter(f"cannot open the database {url!r}: no database at {path}")
        typer.echo(current(url) or "empty (run `hierctl db upgrade`)")
