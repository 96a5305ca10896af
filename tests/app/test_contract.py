"""The published OpenAPI contract, checked by Schemathesis against a real ``hierctl serve``.

All checks, bounded (a few examples per operation, ~1 min on 2 cores), with the caps lowered
so that generated runs and plans are tiny; exclusions in tests/app/schemathesis.toml, each
with its reason. Any check failure fails the test (and so CI, which runs the whole suite).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from tests.app.conftest import Server

HERE = Path(__file__).parent
CAPS = {  # generated runs are at most 2 days of a 4-customer world
    "HIERCTL_MAX_DAYS": "2",
    "HIERCTL_MAX_CUSTOMERS": "4",
    "HIERCTL_MAX_VEHICLES": "2",
    "HIERCTL_MAX_PLAN_CUSTOMERS": "6",
    "HIERCTL_MAX_RUN_STEPS": "20000",
    "HIERCTL_MAX_STUDY_RUNS": "4",
    "HIERCTL_PLAN_TIMEOUT_S": "5",
}
BUDGET_S = 150  # the CI suite must stay well under 20 min


def test_the_server_keeps_its_published_contract(tmp_path) -> None:
    srv = Server(tmp_path, run_workers=1, env=CAPS).start()
    st = Path(sys.executable).with_name("st")
    cmd = [
        str(st), "--config-file", str(HERE / "schemathesis.toml"), "run",
        f"{srv.url}/openapi.json", "--max-examples", "6",
        "--generation-deterministic", "--request-timeout", "10", "--workers", "2",
    ]  # fmt: skip
    t0 = time.monotonic()
    try:
        out = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=BUDGET_S)
    finally:
        srv.stop()
    report = out.stdout[-6000:] + out.stderr[-2000:]
    (tmp_path / "schemathesis.out").write_text(out.stdout)
    assert out.returncode == 0, report
    assert "failures" not in out.stdout.split("SUMMARY")[-1].lower() or " 0 failures" in report
    print(f"schemathesis: {time.monotonic() - t0:.0f} s")
