"""A PostgreSQL restart while a run executes on a real server (issue 34): the run goes on
(its task waits for the database, app/execution/runner.py), succeeds with every day stored
once, and its days are those of the same run without the outage."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.app.conftest import ROOT, Server, finished_run
from tests.worlds import TINY_RUN

SERVER_BACKENDS = ["postgresql"]
RUN = {**TINY_RUN, "days": 8}


def _get(c: httpx.Client, path: str) -> dict | None:
    """The JSON of a GET, or None while the server cannot reach the database (503)."""
    try:
        r = c.get(path)
    except httpx.HTTPError:
        return None
    return r.json() if r.status_code == 200 else None


def test_a_postgresql_restart_loses_nothing(server: Server) -> None:
    pg_dir = os.environ.get("HIERCTL_TEST_POSTGRES_DIR")
    if not pg_dir:
        pytest.skip("needs the throw-away cluster of tests/postgres.sh (its directory)")
    with server.client() as c:
        run_id = c.post("/runs", json=RUN).json()["id"]
        t0 = time.monotonic()
        while (_get(c, f"/runs/{run_id}") or {}).get("progress", {}).get("days_done", 0) < 1:
            assert time.monotonic() - t0 < 120, "the run never stored its first day"
            time.sleep(0.1)
        before = _get(c, f"/runs/{run_id}")
        assert before is not None and before["progress"]["days_done"] < 8  # mid-run
        subprocess.run([str(ROOT / "tests" / "postgres.sh"), "restart", pg_dir], check=True)
        t1 = time.monotonic()
        while (run := _get(c, f"/runs/{run_id}")) is None or run["status"] in (
            "queued",
            "running",
        ):
            assert time.monotonic() - t1 < 300, f"run {run_id} did not finish: {run}"
            time.sleep(0.2)
        assert run["status"] == "succeeded", run
        days = c.get(f"/runs/{run_id}/days").json()
    assert [d["day"] for d in days] == list(range(1, 9))
    rows = server.query("SELECT day FROM days WHERE run_id = :r ORDER BY day", r=run_id)
    assert [d for (d,) in rows] == list(range(1, 9))  # each day stored once
    calm = finished_run(server, RUN)
    with server.client() as c:
        again = c.get(f"/runs/{calm['id']}/days").json()
    keys = ("customers_served", "customers_planned", "failures", "min_soc_actual")
    assert [[d[k] for k in keys] for d in days] == [[d[k] for k in keys] for d in again]


def test_the_script_restarts(tmp_path: Path) -> None:
    """tests/postgres.sh restart on a directory with no cluster is a clear error."""
    done = subprocess.run(
        [str(ROOT / "tests" / "postgres.sh"), "restart", str(tmp_path)],
        capture_output=True,
        text=True,
    )
    assert done.returncode != 0 and "no cluster to restart" in done.stderr
