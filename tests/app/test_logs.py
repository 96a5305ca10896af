"""JSON log lines (app/logs.py): the formatter, and ``hierctl serve --log-format json`` end to
end, its run tasks' lines included, each with its run id and day."""

from __future__ import annotations

import json
import logging
import logging.config
import sys
from pathlib import Path

from app.logs import JsonFormatter, uvicorn_log_config
from tests.app.conftest import Server, finished_run
from tests.worlds import TINY_RUN

SERVER_BACKENDS = ["sqlite"]


def _record(**extra: object) -> logging.LogRecord:
    record = logging.LogRecord(
        "hierctl.runner", logging.INFO, __file__, 1, "run %s: %s", (3, "x"), None
    )
    record.__dict__.update(extra)
    return record


def test_a_line_is_one_json_object_with_the_run_and_day() -> None:
    line = json.loads(JsonFormatter().format(_record(run_id=3, day=2)))
    assert line["message"] == "run 3: x" and line["logger"] == "hierctl.runner"
    assert (line["level"], line["run_id"], line["day"]) == ("info", 3, 2)
    assert line["time"].endswith("+00:00")
    # a line written "run %s: ..." names its run without an extra
    assert json.loads(JsonFormatter().format(_record()))["run_id"] == 3
    other = logging.LogRecord("hierctl", logging.INFO, __file__, 1, "day %s", (3,), None)
    assert "run_id" not in json.loads(JsonFormatter().format(other))


def test_a_line_carries_the_traceback() -> None:
    try:
        raise ValueError("boom")
    except ValueError:
        record = _record()
        record.exc_info = sys.exc_info()
    line = json.loads(JsonFormatter().format(record))
    assert "ValueError: boom" in line["exception"] and "\n" not in JsonFormatter().format(record)


def test_uvicorns_config_is_valid() -> None:
    logging.config.dictConfig(uvicorn_log_config("info"))
    logger = logging.getLogger("hierctl")
    assert isinstance(logger.handlers[0].formatter, JsonFormatter)
    logging.config.dictConfig({"version": 1, "disable_existing_loggers": False})


def test_serve_writes_json_lines_with_run_and_day(tmp_path: Path) -> None:
    srv = Server(tmp_path, run_workers=1, extra_args=["--log-format", "json"])
    srv.start()
    try:
        run = finished_run(srv, {**TINY_RUN, "days": 2})
    finally:
        srv.stop()
    text = "".join(p.read_text() for p in tmp_path.glob("server-*.log"))
    lines = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
    stored = [x for x in lines if x.get("run_id") == run["id"] and "day" in x]
    assert [x["day"] for x in stored] == [1, 2], text[-2000:]
