"""Database engine and sessions: SQLite gets WAL, a busy timeout and foreign keys on connect."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

from sqlalchemy import CursorResult, Engine, Executable, create_engine, event
from sqlalchemy.orm import Session, sessionmaker


def rowcount(session: Session, statement: Executable) -> int:
    """Execute an UPDATE, DELETE or INSERT in ``session``; the number of rows it matched.

    ``Session.execute`` is typed as returning a plain ``Result`` whatever the statement; for
    DML it is a ``CursorResult``, the one that has ``rowcount``."""
    return cast("CursorResult[Any]", session.execute(statement)).rowcount


def db_reason(e: BaseException) -> str:
    """The driver's message of a database error in one line (``OperationalError: database is
    locked``), without the SQL statement SQLAlchemy appends."""
    orig = getattr(e, "orig", None)
    return f"{type(orig or e).__name__}: {orig or e}".splitlines()[0]


@dataclass(frozen=True)
class Pool:
    """A process's connections: ``size`` kept open, ``overflow`` more at a peak, and how long
    a checkout waits for one (past it SQLAlchemy raises ``sqlalchemy.exc.TimeoutError``,
    which the API answers with a 503). SQLAlchemy's defaults (5 + 10, 30 s) made a burst of
    writes hold every thread of the server for 30 s, then answer 500."""

    size: int = 5
    overflow: int = 10
    timeout_s: float = 30.0


def make_engine(url: str, busy_timeout_ms: int = 30_000, pool: Pool | None = None) -> Engine:
    """An engine for ``url``; for SQLite, every connection uses WAL and waits for the lock.

    WAL lets the API read while a worker commits a day; the busy timeout makes concurrent
    writers (several worker processes) wait instead of failing with "database is locked".
    """
    p = pool or Pool()
    sizes = {"pool_size": p.size, "max_overflow": p.overflow, "pool_timeout": p.timeout_s}
    if not url.startswith("sqlite"):
        return create_engine(url, pool_pre_ping=True, **sizes)
    memory = url in ("sqlite://", "sqlite:///:memory:")  # one connection (SingletonThreadPool)
    engine = create_engine(
        url,
        connect_args={"timeout": busy_timeout_ms / 1000.0, "check_same_thread": False},
        **({} if memory else sizes),
    )

    @event.listens_for(engine, "connect")
    def _pragmas(dbapi_conn, _record) -> None:  # type: ignore[no-untyped-def]
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
        cur.execute("PRAGMA foreign_keys=ON")  # ON DELETE CASCADE of a run's history
        cur.execute("PRAGMA synchronous=NORMAL")  # durable in WAL mode at each commit's end
        cur.close()

    return engine


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)
