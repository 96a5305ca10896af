"""Structured logs: one JSON object per line (``hierctl serve --log-format json``).

Each line has ``time`` (UTC, ISO 8601), ``level``, ``logger`` and ``message``, the
``run_id`` and ``day`` a record carries (passed as ``extra``, or the id of a line written
``"run %s: ..."``, as the supervisor's are), and ``exception`` with the traceback of a
record that has one: what a log collector (Loki, Elasticsearch, CloudWatch) indexes
without parsing prose. The server's own records and uvicorn's go through it; the run tasks'
records on the embedded cluster's workers and on an external cluster's too, by a worker
plugin the server registers.
"""

from __future__ import annotations

import json
import logging
import sys
from datetime import UTC, datetime
from typing import Any, Literal

from distributed import WorkerPlugin

LogFormat = Literal["text", "json"]
CONTEXT = ("run_id", "day")  # the record attributes a line carries when set


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
        }
        for key in CONTEXT:
            value = getattr(record, key, None)
            if value is not None:
                line[key] = value
        if "run_id" not in line and (run_id := _run_of(record)) is not None:
            line["run_id"] = run_id
        if record.exc_info:
            line["exception"] = self.formatException(record.exc_info)
        return json.dumps(line, default=str)


def _run_of(record: logging.LogRecord) -> int | None:
    """The run of a record written as the service writes them, ``"run %s: ..."`` with the
    id first (the supervisor's lines), when it was not given as ``extra``."""
    args = record.args
    if not (isinstance(record.msg, str) and record.msg.startswith("run %s")):
        return None
    if isinstance(args, tuple) and args and type(args[0]) is int:
        return args[0]
    return None


def uvicorn_log_config(level: str) -> dict[str, Any]:
    """uvicorn's ``log_config`` for JSON lines: its loggers and ours (``hierctl.*``)."""
    handler = {"class": "logging.StreamHandler", "formatter": "json", "stream": "ext://sys.stderr"}
    loud = level.upper() if level != "trace" else "DEBUG"
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"json": {"()": "app.logs.JsonFormatter"}},
        "handlers": {"json": handler},
        "loggers": {
            name: {"handlers": ["json"], "level": loud, "propagate": False}
            for name in ("uvicorn", "uvicorn.error", "uvicorn.access", "hierctl")
        },
    }


def use_json(logger: str = "hierctl", level: int | None = None) -> None:
    """Every record of ``logger`` as a JSON line on stderr (a worker process's setup)."""
    log = logging.getLogger(logger)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    log.handlers = [handler]
    log.propagate = False
    if level is not None:
        log.setLevel(level)


class JsonLogsPlugin(WorkerPlugin):
    """A Dask worker plugin: the worker's ``hierctl`` records as JSON lines (the run tasks'
    claims, take-overs, stored days and failures with their run and day)."""

    name = "hierctl-json-logs"

    def setup(self, worker: object) -> None:
        use_json(level=logging.INFO)
