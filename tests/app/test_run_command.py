"""`hierctl run` and `hierctl reproduce` on the small preset: real runs, files, clear errors."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from app.cli import cli
from app.commands.reproduce import parse_seeds
from app.execution import cluster

runner = CliRunner(env={"COLUMNS": "1000"})  # wide: rich wraps long paths mid-word


def test_run_writes_results_and_figures(tmp_path) -> None:
    out = tmp_path / "run"
    r = runner.invoke(cli, ["run", "--preset", "small", "--days", "1", "--seed", "2",
                            "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "served/planned per vehicle" in r.output
    # not a terminal: one progress line per day instead of a bar (a bar would print its label)
    assert "days 1/1 (" in r.output and "day 1, served" in r.output
    data = json.loads((out / "results.json").read_text())
    assert len(data["days"]) == 1 and data["config"]["seed"] == 2
    for name in ("fig3_routes.png", "fig4_customers_soc.png", "fig5_edge_time_soc.png"):
        assert (out / name).stat().st_size > 1000


def test_no_figures_writes_the_same_results_and_no_png(tmp_path) -> None:
    args = ["run", "--preset", "small", "--days", "1", "--seed", "2"]
    r = runner.invoke(cli, [*args, "--no-figures", "--out", str(tmp_path / "a")])
    assert r.exit_code == 0, r.output
    assert not list((tmp_path / "a").glob("*.png"))
    r = runner.invoke(cli, [*args, "--out", str(tmp_path / "b")])
    a, b = (json.loads((tmp_path / d / "results.json").read_text()) for d in "ab")
    a.pop("timing"), b.pop("timing")  # wall times differ run to run
    for d in (*a["days"], *b["days"]):
        d.pop("planning_s")
    assert a == b


def test_run_reads_a_toml_config(tmp_path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text('days = 1\nreplan = "on_divergence"\n[world]\ntime_limit = 250.0\n')
    r = runner.invoke(cli, ["run", "--preset", "small", "--config", str(cfg),
                            "--out", str(tmp_path / "o")])  # fmt: skip
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "o" / "results.json").read_text())
    assert data["config"]["replan"] == "on_divergence"
    assert data["config"]["world"]["time_limit"] == 250.0


def test_bad_input_is_a_message_not_a_traceback(tmp_path) -> None:
    cases = [
        (["--pe", "1.5"], "p_e"),
        (["--replan", "sometimes"], "replan"),
        (["--preset", "nope"], "unknown 'nope'"),
        (["--focus-edge", "0-3"], "focus-edge"),
        (["--config", str(tmp_path / "missing.toml")], "no such config file"),
    ]
    for args, needle in cases:
        r = runner.invoke(cli, ["run", *args, "--out", str(tmp_path)])
        assert r.exit_code == 2, (args, r.output)
        assert needle in r.output, (args, r.output)
        assert "Traceback" not in r.output


def test_reproduce_runs_both_rates_on_one_world(tmp_path) -> None:
    out = tmp_path / "rep"
    r = runner.invoke(cli, ["reproduce", "--preset", "small", "--days", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "P_E = 0.95: day-1 customers per vehicle" in r.output
    assert "P_E = 0.5: day-1 customers per vehicle" in r.output
    a = json.loads((out / "pe095" / "results.json").read_text())
    b = json.loads((out / "pe05" / "results.json").read_text())
    assert (a["config"]["p_e"], b["config"]["p_e"]) == (0.95, 0.5)
    assert a["world"] == b["world"]  # the same world
    assert (out / "reproduce_pe.png").stat().st_size > 1000
    findings = json.loads((out / "findings.json").read_text())
    assert set(findings["passed"]) == {"d1", "rise", "safe", "fast", "fail", "ondiv"}
    assert findings["passed"]["rise"] is None  # one day cannot show a rise
    assert "the paper's findings on this world (seed 0, 1 day)" in r.output
    r = runner.invoke(cli, ["reproduce", "--preset", "small", "--days", "1", "--no-figures",
                            "--out", str(tmp_path / "bare")])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert not list((tmp_path / "bare").rglob("*.png"))
    assert (tmp_path / "bare" / "findings.json").is_file()


def test_reproduce_across_seeds_gives_each_worlds_findings(tmp_path) -> None:
    out = tmp_path / "seeds"
    r = runner.invoke(cli, ["reproduce", "--preset", "small", "--days", "1", "--seeds", "0-1",
                            "--jobs", "2", "--out", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "seeds passing (of 2)" in r.output
    assert sum(f"runs {k}/4 (" in r.output for k in range(1, 5)) == 4  # a line per run
    many = json.loads((out / "findings.json").read_text())
    assert set(many["seeds"]) == {"0", "1"}
    assert many["passing"]["safe"] == sum(
        s["passed"]["safe"] is True for s in many["seeds"].values()
    )
    assert not (out / "pe095").exists()  # the multi-seed mode keeps no per-run files
    # the same world alone gives the same findings (runs are deterministic)
    one = tmp_path / "one"
    r = runner.invoke(cli, ["reproduce", "--preset", "small", "--days", "1", "--seed", "1",
                            "--out", str(one)])  # fmt: skip
    assert r.exit_code == 0, r.output
    alone = json.loads((one / "findings.json").read_text())
    assert many["seeds"]["1"] == {"passed": alone["passed"], "measured": alone["measured"]}


def test_reproduce_rejects_bad_seeds_with_a_message(tmp_path) -> None:
    for args, needle in [
        (["--seeds", "a-b"], "'a-b' is not a seed"),
        (["--seeds", "5-2"], "'5-2' is not a range"),
        (["--seeds", "1", "--seed", "2"], "not both"),
        (["--seeds", "0-1", "--jobs", "0"], "jobs"),
    ]:
        r = runner.invoke(cli, ["reproduce", *args, "--out", str(tmp_path)])
        assert r.exit_code == 2, (args, r.output)
        assert needle in r.output, (args, r.output)
        assert "Traceback" not in r.output
    assert parse_seeds("0-2, 5,1") == [0, 1, 2, 5]


def test_reproduce_across_seeds_stops_at_once_on_ctrl_c(tmp_path) -> None:
    # ~2 min of runs (~25 s each): an interrupt after a few seconds must not wait for the
    # runs in flight
    cmd = [sys.executable, "-m", "app.cli", "reproduce", "--days", "10", "--seeds", "0-3",
           "--jobs", "2", "--out", str(tmp_path)]  # fmt: skip
    default_sigint = lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)  # noqa: E731
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         preexec_fn=default_sigint)  # fmt: skip
    time.sleep(6)
    p.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    out, _ = p.communicate(timeout=60)
    assert p.returncode == 130, out
    assert time.monotonic() - t0 < 10, out
    assert "interrupted after" in out and "Traceback" not in out
    assert not (tmp_path / "findings.json").exists()


def said(output: str) -> str:
    """The output with rich's error box and its line wrapping undone."""
    return " ".join(output.replace("│", " ").split())


def test_reproduce_refuses_a_scheduler_it_cannot_reach(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1)  # a refused port is retried until then
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        closed = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    cases = [
        (["--scheduler", closed], {}, f"no Dask scheduler at {closed}: Timed out"),
        ([], {"HIERCTL_SCHEDULER": "nowhere"}, "no Dask scheduler at nowhere: missing port"),
    ]
    for args, env, needle in cases:
        r = runner.invoke(cli, ["reproduce", "--preset", "small", "--days", "1", "--seeds", "0-1",
                                *args, "--out", str(tmp_path)], env=env)  # fmt: skip
        assert r.exit_code == 2, (args, r.output)
        assert "'--scheduler'" in said(r.output) and needle in said(r.output), r.output
        assert "runs 1/" not in r.output and "Traceback" not in r.output
    assert not (tmp_path / "findings.json").exists()


def test_config_file_errors_name_the_file_and_the_problem(tmp_path) -> None:
    (tmp_path / "f.toml").write_text("days = \n")
    (tmp_path / "f.json").write_text("{days: 1}")
    (tmp_path / "g.toml").write_text("days = -1\n")
    (tmp_path / "d.toml").mkdir()
    cases = [
        ("f.toml", "f.toml: invalid TOML at line 1, column 8: Invalid value"),
        ("f.json", "f.json: invalid JSON at line 1, column 2: Expecting property name"),
        ("g.toml", "g.toml: days: Input should be greater than or equal to 1"),
        ("d.toml", "d.toml is a directory, not a config file"),
    ]
    for name, needle in cases:
        r = runner.invoke(cli, ["run", "--preset", "small", "--config", str(tmp_path / name),
                                "--out", str(tmp_path / "o")])  # fmt: skip
        assert r.exit_code == 2, (name, r.output)
        assert "'--config'" in said(r.output) and needle in said(r.output), (name, r.output)
    assert not (tmp_path / "o").exists()  # the config is checked before --out is created


def test_bad_out_is_refused_before_anything_is_simulated(tmp_path) -> None:
    file = tmp_path / "file"
    file.write_text("keep me")
    cases = [
        (file, "exists and is not a directory"),
        (file / "sub", "cannot create"),
        (Path("/proc/hierctl-out"), "cannot create"),  # /proc refuses new entries
    ]
    for out, needle in cases:
        for cmd in (["run"], ["reproduce"], ["reproduce", "--seeds", "0-1"]):
            r = runner.invoke(cli, [*cmd, "--preset", "small", "--days", "1", "--out", str(out)])
            assert r.exit_code == 2, (cmd, out, r.output)
            assert "'--out': " in said(r.output) and needle in said(r.output), r.output
            assert "served" not in r.output and "Traceback" not in r.output  # no day ran
    assert file.read_text() == "keep me"
