"""The reference study in the repo (tests/data/reference_study.json.gz): what it holds, and
that the equivalence test on it sees a real effect and none where there is none."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from sim.equivalence import compare

PATH = Path(__file__).resolve().parents[1] / "data" / "reference_study.json.gz"


def _reference() -> dict:
    return json.loads(gzip.decompress(PATH.read_bytes()))


def test_the_reference_is_the_paper_study_of_200_runs_with_its_provenance() -> None:
    assert PATH.stat().st_size < 1_000_000
    ref = _reference()
    spec = ref["spec"]
    assert (spec["preset"], spec["seeds"], spec["p_e"], spec["replan"]) == (
        "paper", list(range(50)), [0.5, 0.95], ["never", "on_divergence"])  # fmt: skip
    assert len(ref["commit"]) >= 40 and ref["machine"] and ref["recorded_at"]
    assert len(ref["runs"]) == 200
    assert all(r["status"] == "succeeded" and len(r["served_per_day"]) == 20 for r in ref["runs"])
    assert all(r["level0"] is not None for r in ref["runs"])


def test_the_reference_against_itself_is_equivalent() -> None:
    runs = _reference()["runs"]
    res = compare(runs, json.loads(json.dumps(runs)))
    assert res["equivalent"] and res["n_worlds"] == 50 and res["n_pairs"] == 200
    assert all(m["mean"] == 0.0 for m in res["metrics"].values())


def test_p_e_05_against_095_is_not_equivalent_on_failures() -> None:
    """The paper's effect, on the reference's 50 worlds: P_E 0.5 fails more."""
    runs = _reference()["runs"]
    a = [r for r in runs if r["p_e"] == 0.5]
    b = [r for r in runs if r["p_e"] == 0.95]
    res = compare(a, b, key=("population", "seed", "replan"))
    assert res["n_pairs"] == 100 and not res["equivalent"]
    for name in ("failed_vehicle_days", "out_of_charge_14"):
        m = res["metrics"][name]
        assert m["equivalent"] is False and m["mean"] > 0, (name, m)
