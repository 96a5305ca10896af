import json
from pathlib import Path

from typer.testing import CliRunner

from app.cli import cli

runner = CliRunner(env={"COLUMNS": "1000"})  # wide: rich wraps long paths mid-word


def test_edge_command_writes_json(tmp_path: Path) -> None:
    out = tmp_path / "edge.json"
    r = runner.invoke(cli, ["edge", "--iterations", "2", "--length", "30", "--json", str(out)])
    assert r.exit_code == 0, r.output
    data = json.loads(out.read_text())
    it = data["iterations"][0]
    for key in (
        "executed_time",
        "executed_energy",
        "planned_time",
        "soc_arrival",
        "solve_ms_median",
        "solve_ms_max",
        "fallbacks",
        "trace",
    ):
        assert key in it
    assert data["config"]["length"] == 30.0


def said(output: str) -> str:
    """The output with rich's error box and its line wrapping undone."""
    return " ".join(output.replace("│", " ").split())


def test_edge_command_bad_option_is_a_message(tmp_path: Path) -> None:
    positive = "must be a positive finite number"
    cases = [
        (["--v-max", "-3"], f"'--v-max': {positive}"),
        (["--v-max", "inf"], f"'--v-max': {positive}"),
        (["--length", "nan"], f"'--length': {positive}"),
        (["--length", "1e300"], "beyond the 500 s step cap"),
        (["--deadline", "0"], f"'--deadline': {positive} of seconds"),
        (["--deadline", "-1"], f"'--deadline': {positive} of seconds"),
        (["--alpha", "inf"], "'--alpha / --alpha-high': need finite rates"),
        (["--soc-start", "150"], "'--soc-start': must be in [0, 100]"),
        (["--soc-ref", "60", "--soc-start", "50"], "'--soc-ref': need 0 <= soc_ref <= soc_start"),
        (["-N", "1"], "'-N': Input should be greater than or equal to 2"),
        (["--json", str(tmp_path)], f"'--json': {tmp_path} is a directory, not a file"),
        (["--json", "/proc/hierctl/e.json"], "'--json': cannot create /proc/hierctl"),
    ]
    for args, needle in cases:
        r = runner.invoke(cli, ["edge", "--iterations", "1", *args])
        assert r.exit_code == 2, (args, r.output)
        assert needle in said(r.output), (args, r.output)
        assert "analytic bang-bang" not in r.output  # refused before the first traversal


def rows(output: str) -> list[list[str]]:
    """The table's rows (other output, e.g. a solver banner, may come first)."""
    return [ln.split() for ln in output.splitlines() if ln.split()[:1] and ln.split()[0].isdigit()]


def test_an_empty_battery_strands_the_traversal() -> None:
    # α = 50 empties the battery within metres; the plan (α̂ = prior 0.5) meets SOC_ref
    r = runner.invoke(cli, ["edge", "--alpha", "50", "--iterations", "1"])
    assert r.exit_code == 0, r.output
    (row,) = rows(r.output)
    assert row[-1] == "strand" and row[4] == "-", r.output  # no arrival, no time ratio
    assert float(row[3]) < 2.0  # executed time: stopped at the strand, not driven on at SOC 0


def test_a_plan_that_cannot_meet_soc_ref_is_flagged(tmp_path: Path) -> None:
    # iteration 2 plans with the α̂ learned from iteration 1: ~150 % of the battery
    out = tmp_path / "e.json"
    r = runner.invoke(cli, ["edge", "--alpha", "3", "--iterations", "2", "--soc-ref", "10",
                                 "--json", str(out)])  # fmt: skip
    assert r.exit_code == 0, r.output
    second = rows(r.output)[1]
    assert second[-2:] == ["strand", "S"], r.output
    it = json.loads(out.read_text())["iterations"][1]
    assert it["planned_energy"] > it["soc_ref"] and it["soc_violated"] and it["stranded"]
    assert not it["arrived"] and it["soc_arrival"] == 0.0


def test_ctrl_c_stops_the_command_with_130_and_writes_nothing(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "edge.json"
    # 40 traversals of a long edge (~10 s of work), interrupted 2 s in, mid-traversal
    # or inside a batch IPOPT solve (which used to swallow the SIGINT)
    cmd = [sys.executable, "-m", "app.cli", "edge", "--length", "120", "--v-max", "5"]
    proc = subprocess.Popen(
        [*cmd, "--iterations", "40", "--json", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a Ctrl-C the child can receive even where this process ignores SIGINT (a job a
        # non-interactive shell put in the background: the child would inherit SIG_IGN)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stdout is not None
    assert proc.stdout.readline().startswith("edge 120 m")  # imported, now driving
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted; nothing written" in err
    assert "Traceback" not in err
    assert not out.exists()
