"""A run's status, declared once: the state machine (app/execution/lifecycle.py), the API's schemas,
the database's CHECK constraint (migration 0008) and docs/service.md's table all take it
from here (tests/app/test_lifecycle.py holds the docs to it)."""

from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"
    INTERRUPTED = "interrupted"


def status_check_sql(column: str = "status") -> str:
    """The SQL condition that the column holds one of the statuses."""
    return f"{column} IN ({', '.join(repr(s.value) for s in RunStatus)})"
