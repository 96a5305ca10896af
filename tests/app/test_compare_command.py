"""`hierctl study compare`: files of each kind, the verdict as the exit code, and bad input
as a one-line message (exit 2) naming what is wrong."""

from __future__ import annotations

import copy
import csv
import gzip
import json
from pathlib import Path

from typer.testing import CliRunner

from app.cli import cli
from app.study_files import CSV_COLUMNS, csv_row

runner = CliRunner(env={"COLUMNS": "1000"})
DAYS = 20
SPEC = {"preset": "paper", "days": DAYS, "config": {}, "conditioned": False,
        "seeds": [0, 1, 2, 3, 4, 5], "p_e": [0.5, 0.95], "replan": ["never"]}  # fmt: skip


def _row(seed: int, p_e: float, served: int, fail_day: int | None) -> dict:
    fails = [int(fail_day == d + 1) for d in range(DAYS)]
    return {"population": "all", "seed": seed, "p_e": p_e, "replan": "never", "run_id": seed,
            "status": "succeeded", "days_done": DAYS, "n_vehicles": 2,
            "served_per_day": [served] * DAYS, "planned_per_day": [served + 1] * DAYS,
            "failures_per_day": fails, "strands_per_day": fails,
            "failed_vehicle_days": sum(fails), "first_failure_day": fail_day,
            "unreachable_day1": 0, "wall_s": 1.0,
            "level0": {"arrivals_below_beyond_tol": 0, "time_rises_same_model": 0,
                       "lmpc_fallbacks": 0}}  # fmt: skip


def _study(path: Path, **spec_changes) -> Path:
    # P_E 0.5 fails on day 6 + seed % 3 in every world, 0.95 never: a real effect
    rows = [_row(s, 0.5, 13 + s % 2, 6 + s % 3) for s in range(6)]
    rows += [_row(s, 0.95, 12 + s % 2, None) for s in range(6)]
    path.write_text(json.dumps({"spec": {**SPEC, **spec_changes}, "runs": rows}))
    return path


def _cmp(tmp_path: Path, *args: str):
    return runner.invoke(cli, ["study", "compare", *args, "--out", str(tmp_path / "cmp")])


def test_a_study_compared_with_itself_is_equivalent(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    r = _cmp(tmp_path, str(a), str(a))
    assert r.exit_code == 0, r.output
    assert "verdict: EQUIVALENT on every metric" in r.output
    rec = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert rec["equivalent"] and rec["n_pairs"] == 12 and rec["n_worlds"] == 6
    assert all(m["mean"] == 0 for m in rec["metrics"].values())
    assert (tmp_path / "cmp" / "compare.png").stat().st_size > 5000


def test_p_e_05_against_095_is_not_equivalent_on_failures(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    r = _cmp(tmp_path, str(a), str(a), "--a-filter", "p_e=0.5", "--b-filter", "p_e=0.95")
    assert r.exit_code == 1, r.output
    rec = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert rec["pair_key"] == ["population", "seed", "replan"] and rec["n_pairs"] == 6
    assert {"failed_vehicle_days", "out_of_charge_14", "first_failure_day"} <= set(
        rec["not_equivalent_on"]
    )
    assert rec["metrics"]["served_per_day"]["mean"] == 1.0
    # a wide enough margin on everything that moved says equivalent
    wide = [f"--margin={m}=1000" for m in rec["not_equivalent_on"]]
    r = _cmp(tmp_path, str(a), str(a), "--a-filter", "p_e=0.5", "--b-filter", "p_e=0.95", *wide)
    assert r.exit_code == 0, r.output


def test_gzip_json_and_csv_read_the_same_study(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    gz = tmp_path / "a.json.gz"
    gz.write_bytes(gzip.compress(a.read_bytes()))
    rows = json.loads(a.read_text())["runs"]
    with (tmp_path / "a.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, CSV_COLUMNS)
        w.writeheader()
        w.writerows(csv_row(x) for x in rows)
    r = _cmp(tmp_path, str(gz), str(tmp_path / "a.csv"))
    assert r.exit_code == 0, r.output


def test_unfinished_and_unpaired_cells_are_reported(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    data = json.loads(a.read_text())
    data["runs"][0]["status"] = "failed"
    del data["runs"][1]
    b = tmp_path / "b.json"
    b.write_text(json.dumps(data))
    r = _cmp(tmp_path, str(a), str(b))
    assert "unpaired: population all, seed 0, p_e 0.5, replan never: unfinished: B failed" in (
        r.output
    )
    assert "seed 1, p_e 0.5, replan never: only in A" in r.output
    rec = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert len(rec["unpaired"]) == 2 and rec["n_pairs"] == 10


def test_bad_input_is_a_message(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    other = _study(tmp_path / "o.json", preset="delivery")
    longer = _study(tmp_path / "l.json", days=30)
    broken = tmp_path / "broken.json"
    broken.write_text('{"runs": [')
    notstudy = tmp_path / "x.json"
    notstudy.write_text(json.dumps({"hello": 1}))
    cases = [
        ([str(a), str(tmp_path / "nope.json")], "nope.json: no such file"),
        ([str(a), str(broken)], "not valid JSON (line 1"),
        ([str(a), str(notstudy)], "not a study.json"),
        ([str(a), str(other)], 'preset: "paper" in A against "delivery" in B'),
        ([str(a), str(longer)], "days: 20 in A against 30 in B"),
        ([str(a), str(a), "--margin", "speed=1"], "unknown metric 'speed'"),
        ([str(a), str(a), "--margin", "served_per_day=-1"], "positive number"),
        ([str(a), str(a), "--margin", "served_per_day"], "is not NAME=VALUE"),
        ([str(a), str(a), "--allow-different", "colour"], "unknown field 'colour'"),
        ([str(a), str(a), "--a-filter", "p_e=2"], "no cell left after the filters"),
        ([str(a), str(a), "--a-filter", "speed=2"], "unknown field 'speed'"),
    ]
    for args, needle in cases:
        r = _cmp(tmp_path, *args)
        assert r.exit_code == 2, (args, r.output)
        assert needle in r.output, (args, r.output)
        assert "Traceback" not in r.output
    r = _cmp(tmp_path, str(a), str(other), "--allow-different", "preset")
    assert r.exit_code == 0, r.output
    # nothing stored was touched: the files are as they were
    assert json.loads(a.read_text())["spec"] == SPEC


def test_a_grid_that_differs_needs_allow_different(tmp_path) -> None:
    a = _study(tmp_path / "a.json")
    data = json.loads(a.read_text())
    fewer = copy.deepcopy(data)
    fewer["runs"] = [x for x in fewer["runs"] if x["seed"] < 4]
    b = tmp_path / "b.json"
    b.write_text(json.dumps(fewer))
    r = _cmp(tmp_path, str(a), str(b))
    assert r.exit_code == 2 and "grid:" in r.output, r.output
    r = _cmp(tmp_path, str(a), str(b), "--allow-different", "grid")
    assert r.exit_code == 0, r.output
    assert r.output.count("only in A") == 4
