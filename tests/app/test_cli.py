"""The console script is installed, documents its commands and refuses bad input cleanly."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner(env={"COLUMNS": "1000"})  # wide: rich wraps long paths mid-word


def said(output: str) -> str:
    """The output with rich's error box and its line wrapping undone."""
    return " ".join(output.replace("│", " ").split())


def test_help_lists_commands() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "app.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    assert "edge" in out
    assert "Level 1" in out


@pytest.mark.parametrize(
    "command", [[], ["run"], ["reproduce"], ["edge"], ["serve"], ["db"], ["db", "current"]]
)
def test_help_shows_flags_as_flags(command: list[str]) -> None:
    r = runner.invoke(cli, [*command, "--help"])
    assert r.exit_code == 0, r.output
    assert "<bool>" not in r.output
    assert re.search(r"--help\s+Show this message", r.output), r.output
    if command == ["reproduce"]:
        assert re.search(r"--on-divergence\s+Also run", r.output), r.output
    if command == ["run"]:
        assert "<int>" in r.output  # options that take a value still show their type


SERVE_CASES = [
    (["--port", "99999"], {}, "Invalid value for '--port'"),
    (["--port", "-1"], {}, "Invalid value for '--port'"),
    (["--run-workers", "100"], {}, "--run-workers: Input should be less than or equal to 64"),
    ([], {"HIERCTL_RUN_WORKERS": "abc"}, "HIERCTL_RUN_WORKERS: Input should be a valid integer"),
    (["--log-level", "bogus"], {}, "Invalid value for '--log-level'"),
    (["--database-url", "notaurl"], {}, "not a usable SQLAlchemy URL 'notaurl'"),
    (["--data-dir", "FILE"], {}, "--data-dir: FILE is not a directory"),
    # an empty HIERCTL_DATABASE_URL means unset, as Settings.url() reads it
    (["--data-dir", "FILE"], {"HIERCTL_DATABASE_URL": ""}, "--data-dir: FILE is not a directory"),
]


@pytest.mark.parametrize(("args", "env", "needle"), SERVE_CASES)
def test_serve_refuses_bad_input_before_starting(
    tmp_path: Path, args: list[str], env: dict[str, str], needle: str
) -> None:
    file = tmp_path / "file"
    file.write_text("keep me")
    args = [str(file) if a == "FILE" else a for a in args]
    if "--data-dir" not in args:
        args += ["--data-dir", str(tmp_path / "data")]
    clean = {k: v for k, v in os.environ.items() if not k.startswith("HIERCTL_")}
    env = {**clean, "COLUMNS": "1000", **env}
    # a real process: a check that fails to refuse would start the server (timeout)
    p = subprocess.run([sys.executable, "-m", "app.cli", "serve", *args], capture_output=True,
                       text=True, timeout=60, env=env, cwd=tmp_path)  # fmt: skip
    out = p.stdout + p.stderr
    assert p.returncode == 2, out
    assert needle.replace("FILE", str(file)) in said(out), out
    assert "Traceback" not in out and "Uvicorn running" not in out
    assert file.read_text() == "keep me"


def test_db_current_reports_a_missing_database_without_creating_it(tmp_path: Path) -> None:
    missing = tmp_path / "x" / "never.db"
    r = runner.invoke(cli, ["db", "current", "--database-url", f"sqlite:///{missing}"])
    assert r.exit_code == 2, r.output
    assert f"no database at {missing}" in said(r.output)
    assert not (tmp_path / "x").exists()
    # the default file in the data directory: neither the file nor the directory appears
    data = tmp_path / "data"
    r = runner.invoke(cli, ["db", "current"], env={"HIERCTL_DATA_DIR": str(data),
                                                        "HIERCTL_DATABASE_URL": None})  # fmt: skip
    assert r.exit_code == 2, r.output
    assert f"no database at {data / 'hierctl.db'}" in said(r.output)
    assert not data.exists()


def _hierctl_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith("HIERCTL_")}


def test_serve_hands_its_options_to_the_app_as_settings(tmp_path: Path, monkeypatch) -> None:
    """The options become one Settings object that every server process gets (pickled into
    each of several), not variables of the environment; with several processes the database
    is upgraded once, here, and one embedded cluster serves them all."""
    import pickle

    from app.commands import serve
    from app.execution import cluster

    for k in _hierctl_env():
        monkeypatch.delenv(k)
    monkeypatch.setenv("HIERCTL_LEASE_S", "7")  # a variable the options leave alone
    got: list[tuple] = []
    monkeypatch.setattr(serve, "_run_uvicorn", lambda settings, *a: got.append((settings, a)))

    class FakeCluster:
        scheduler_address = "tcp://127.0.0.1:1"
        closed = False

        def close(self) -> None:
            self.closed = True

    fake = FakeCluster()
    monkeypatch.setattr(cluster, "embedded_cluster", lambda workers, nice: fake)
    url = f"sqlite:///{tmp_path / 'h.db'}"
    args = ["serve", "--database-url", url, "--run-workers", "3", "--port", "0"]
    r = runner.invoke(cli, args)
    assert r.exit_code == 0, r.output
    r = runner.invoke(cli, [*args, "--workers", "2", "--data-dir", str(tmp_path / "d")])
    assert r.exit_code == 0, r.output
    (one, a1), (two, a2) = got
    assert (one.database_url, one.run_workers, one.lease_s, one.scheduler) == (url, 3, 7.0, None)
    assert one.startup_tasks and a1 == ("127.0.0.1", 0, 1, "info")
    assert (two.database_url, two.data_dir, two.run_workers) == (url, tmp_path / "d", 3)
    assert two.scheduler == fake.scheduler_address and not two.startup_tasks and fake.closed
    assert a2[2] == 2
    assert (tmp_path / "h.db").exists()  # upgraded once by the command itself
    assert _hierctl_env() == {"HIERCTL_LEASE_S": "7"}  # nothing written
    factory = pickle.loads(pickle.dumps(serve.AppFactory(two)))  # what each process gets
    assert factory.settings == two


def test_serve_with_two_server_processes_answers_on_its_settings(tmp_path: Path) -> None:
    """``--workers 2``: two uvicorn processes made from the pickled settings, on the
    database the command was given (not the environment's) and on one embedded cluster."""
    from tests.app.conftest import Server

    url = f"sqlite:///{tmp_path / 'given.db'}"
    srv = Server(tmp_path, run_workers=1, database_url=url, extra_args=["--workers", "2"],
                 env={"HIERCTL_DATABASE_URL": f"sqlite:///{tmp_path / 'env.db'}"})  # fmt: skip
    srv.start()
    try:
        with srv.client() as c:
            r = c.post("/runs", json={"preset": "small", "days": 1})
            assert r.status_code == 202, r.text
            run_id = r.json()["id"]
        assert srv.query("SELECT id FROM runs") == [(run_id,)]
    finally:
        srv.stop()
    assert not (tmp_path / "env.db").exists()
