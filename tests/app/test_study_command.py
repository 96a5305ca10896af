"""`hierctl study` on the small preset: real runs on an embedded Dask cluster, the outputs,
clear errors, and a study killed outright (its whole process group) that the same command
resumes without recomputing a stored day."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import create_engine, text
from sqlalchemy.exc import OperationalError
from sqlalchemy.pool import NullPool
from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner(env={"COLUMNS": "1000"})
ROOT = Path(__file__).resolve().parents[2]


def _args(tmp_path: Path, *extra: str) -> list[str]:
    return ["study", "--preset", "small", "--seeds", "0-1", "--pe", "0.5,0.95",
            "--replan", "never", "--days", "2", "--out", str(tmp_path / "out"),
            "--database-url", f"sqlite:///{tmp_path / 'h.db'}", "--jobs", "2", *extra]  # fmt: skip


def test_a_study_writes_its_table_statistics_and_figures(tmp_path) -> None:
    r = runner.invoke(cli, _args(tmp_path, "--max-fail-rate", "0.2"))
    assert r.exit_code == 0, r.output
    assert "study 1 (new): 4 runs" in r.output
    assert "runs 4/4 done, 0 failed" in r.output  # the progress line (not a terminal)
    out = tmp_path / "out"
    record = json.loads((out / "study.json").read_text())
    assert record["stats"]["complete"] and record["progress"]["runs_succeeded"] == 4
    assert record["workers"] == 2 and record["span_s"] > 0
    rows = list(csv.DictReader((out / "study.csv").open()))
    assert sorted((r["seed"], r["p_e"]) for r in rows) == [
        ("0", "0.5"), ("0", "0.95"), ("1", "0.5"), ("1", "0.95")
    ]  # fmt: skip
    assert all(len(r["served_per_day"].split()) == 2 for r in rows)
    for name in ("study_fail_rate.png", "study_served.png", "study_first_failure.png"):
        assert (out / name).stat().st_size > 1000
    # again: nothing to run, the same study, the same numbers
    r2 = runner.invoke(cli, _args(tmp_path, "--max-fail-rate", "0.2"))
    assert r2.exit_code == 0, r2.output
    assert "study 1 (stored; 0 runs resumed)" in r2.output
    again = json.loads((out / "study.json").read_text())
    assert again["stats"] == record["stats"] and again["span_s"] == record["span_s"]
    assert again["workers"] is None  # nothing was left to run
    # the stored study against its own study.json: the same rows, every difference 0
    r3 = runner.invoke(cli, ["study", "compare", "1", str(out / "study.json"), "--out",
                             str(tmp_path / "cmp"), "--database-url",
                             f"sqlite:///{tmp_path / 'h.db'}"])  # fmt: skip
    assert r3.exit_code == 0, r3.output
    assert "4 paired cells over 2 worlds" in r3.output and "EQUIVALENT" in r3.output
    r4 = runner.invoke(cli, ["study", "compare", "7", str(out / "study.json"), "--out",
                             str(tmp_path / "cmp"), "--database-url",
                             f"sqlite:///{tmp_path / 'h.db'}"])  # fmt: skip
    assert r4.exit_code == 2 and "study 7: not in the database" in r4.output, r4.output


def test_bad_input_is_a_message(tmp_path, monkeypatch) -> None:
    from app.execution import cluster

    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "2s")
    cases = [
        (["--pe", "0.5,x"], "--pe"),
        (["--pe", "1.5"], "between 0 and 1"),
        (["--seeds", "3-1"], "--seeds"),
        (["--replan", "sometimes"], "--replan"),
        (["--preset", "nope"], "unknown 'nope'"),
        (["--scheduler", "tcp://127.0.0.1:9"], "no Dask scheduler"),
    ]
    for extra, needle in cases:
        args = _args(tmp_path)
        for i in range(0, len(extra), 2):  # replace the option where it is given
            if extra[i] in args:
                args[args.index(extra[i]) + 1] = extra[i + 1]
            else:
                args += extra[i : i + 2]
        r = runner.invoke(cli, args)
        assert r.exit_code == 2, (extra, r.output)
        assert needle in r.output, (extra, r.output)
        assert "Traceback" not in r.output


def test_a_study_hands_its_settings_to_the_service(tmp_path, monkeypatch) -> None:
    """The options become the settings of the one bootstrap (app/bootstrap.py), on the
    database opened for the study; the environment is neither read for the URL given nor
    written."""
    from app import bootstrap
    from app.commands.study import POLL_S

    for k in [k for k in os.environ if k.startswith("HIERCTL_")]:
        monkeypatch.delenv(k)
    elsewhere = f"sqlite:///{tmp_path / 'env.db'}"
    monkeypatch.setenv("HIERCTL_DATABASE_URL", elsewhere)
    monkeypatch.setenv("HIERCTL_STARTUP_TASKS", "0")  # a study upgrades its database anyway
    seen: list[tuple] = []

    class Opened(Exception):
        pass

    @contextmanager
    def recording(config, database=None):
        seen.append((config, database, dict(os.environ)))
        raise Opened
        yield

    monkeypatch.setattr(bootstrap, "open_service", recording)
    args = _args(tmp_path)
    args[args.index("--jobs") + 1] = "3"
    r = runner.invoke(cli, args)
    assert isinstance(r.exception, Opened), r.output
    ((config, database, env),) = seen
    url = f"sqlite:///{tmp_path / 'h.db'}"
    s = config.settings
    assert (s.database_url, s.run_workers, s.scheduler, s.startup_tasks) == (url, 3, None, True)
    assert s.max_study_runs == 10**6  # the user's own machine: no server cap
    assert (config.runs, config.watch_s, config.first_tick) == (frozenset({1, 2, 3, 4}), POLL_S,
                                                                True)  # fmt: skip
    assert database.url == url and (tmp_path / "h.db").exists()
    assert (
        env["HIERCTL_DATABASE_URL"] == elsewhere and os.environ["HIERCTL_DATABASE_URL"] == elsewhere
    )
    assert not (tmp_path / "env.db").exists()


def _stored(url: str) -> dict[int, list[tuple]]:
    engine = create_engine(url, poolclass=NullPool)
    try:
        with engine.connect() as conn:
            rows = conn.execute(
                text("SELECT run_id, day, id, finished_at FROM days ORDER BY run_id, day")
            ).all()
    except OperationalError:  # not migrated yet
        return {}
    finally:
        engine.dispose()
    days: dict[int, list[tuple]] = {}
    for r in rows:
        days.setdefault(r.run_id, []).append((r.day, r.id, r.finished_at))
    return days


def test_a_killed_study_resumes_without_recomputing(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'h.db'}"
    args = _args(tmp_path)
    args[args.index("--days") + 1] = "12"
    env = {**os.environ, "HIERCTL_LEASE_S": "3", "COLUMNS": "1000"}
    log = (tmp_path / "first.log").open("w")
    cmd = [sys.executable, "-m", "app.cli", *args]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        t0 = time.monotonic()
        while True:  # some days stored, the study not done
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            if (tmp_path / "h.db").exists() and sum(map(len, _stored(url).values())) >= 6:
                break
            assert time.monotonic() - t0 < 180
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the command and its Dask workers: no clean-up
        proc.wait()
    before = _stored(url)
    assert 6 <= sum(map(len, before.values())) < 4 * 12
    r = subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=ROOT, env=env,
                       capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert "study 1 (stored" in r.stdout
    after = _stored(url)
    assert sorted(after) == sorted(before) or len(after) == 4
    assert all([d for d, *_ in days] == list(range(1, 13)) for days in after.values())
    for run_id, days in before.items():  # every day stored before the kill is kept as it was
        assert after[run_id][: len(days)] == days
    record = json.loads((tmp_path / "out" / "study.json").read_text())
    assert record["stats"]["complete"] and record["progress"]["runs_succeeded"] == 4
