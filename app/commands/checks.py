"""Up-front checks of command-line input, shared by the commands.

A bad value is a one-line usage error (``typer.BadParameter``: exit 2) raised before any
simulation or server starts, so a typo never costs a computed result or shows a traceback.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from app.settings import Settings


def bad(option: str, message: str) -> typer.BadParameter:
    """The usage error of one option, worded like click's own: Invalid value for '--out': …"""
    return typer.BadParameter(message, param_hint=f"'{option}'")


def output_dir(path: Path, option: str = "--out") -> Path:
    """Create the output directory ``path`` now, or say why it cannot be."""
    try:
        if path.exists() and not path.is_dir():
            raise bad(option, f"{path} exists and is not a directory")
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise bad(option, f"cannot create {path}: {e.strerror}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise bad(option, f"{path} is not writable")
    return path


def output_file(path: Path, option: str) -> Path:
    """Check that the file ``path`` can be written later; an existing file is left untouched
    (opening it now would truncate it, and the command may yet fail)."""
    if path.is_dir():
        raise bad(option, f"{path} is a directory, not a file")
    output_dir(path.parent, option)
    if path.exists() and not os.access(path, os.W_OK):
        raise bad(option, f"{path} is not writable")
    return path


def _setting_name(field: str, options: Collection[str]) -> str:
    """The command-line option if it was given, else the variable the value came from."""
    return f"--{field.replace('_', '-')}" if field in options else f"HIERCTL_{field.upper()}"


def load_settings(given: Mapping[str, Any] | None = None) -> Settings:
    """The service settings: the command line's ``given`` values (field → value) over the
    ``HIERCTL_*`` variables; a bad value names its option or variable."""
    from pydantic import ValidationError

    from app.settings import Settings

    given = dict(given or {})
    try:
        return Settings(**given)
    except ValidationError as e:
        errors = [
            f"{_setting_name(str(err['loc'][0]), given)}: {err['msg']} (got {err['input']!r})"
            for err in e.errors()
        ]
        raise typer.BadParameter("; ".join(errors)) from None


def database_url(settings: Settings, options: Collection[str] = ()) -> str:
    """The URL in force; for the default SQLite file its directory is created (or the reason
    it cannot be is named)."""
    if settings.database_url is None:
        name = _setting_name("data_dir", options)
        if settings.data_dir.exists() and not settings.data_dir.is_dir():
            raise typer.BadParameter(f"{name}: {settings.data_dir} is not a directory")
        try:
            return settings.url()
        except OSError as e:
            raise typer.BadParameter(
                f"{name}: cannot create {settings.data_dir}: {e.strerror}"
            ) from None
    return settings.url()


@contextmanager
def database_errors(url: str) -> Iterator[None]:
    """A bad URL, an unreachable database or an unknown revision: a message, not a traceback."""
    from alembic.util.exc import CommandError
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError, OperationalError

    try:  # the URL as shown: without its password
        shown = repr(make_url(url).render_as_string(hide_password=True))
    except ArgumentError:
        shown = repr(url)
    try:
        yield
    except (ArgumentError, NoSuchModuleError) as e:
        raise typer.BadParameter(f"not a usable SQLAlchemy URL {shown}: {e}") from None
    except ImportError as e:
        raise typer.BadParameter(f"the database driver for {shown} is not installed: {e}") from None
    except OperationalError as e:
        raise typer.BadParameter(f"cannot open the database {shown}: {e.orig}") from None
    except CommandError as e:
        raise typer.BadParameter(str(e)) from None


def sqlite_file(url: str) -> Path | None:
    """The file of a SQLite URL (None: another database, in memory or a URI filename)."""
    from sqlalchemy.engine import make_url

    u = make_url(url)
    db = u.database
    if u.get_backend_name() != "sqlite" or not db or db == ":memory:" or db.startswith("file:"):
        return None
    return Path(db)
