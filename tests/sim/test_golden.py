"""Stored reference results (as do-mpc keeps them), as data: the `small` preset (2 days) and
the `paper` preset (3 days), seed 0, under ``tests/data/golden/``.

Counts, nodes, flags and strings must match exactly, floats within ``sim.reference``'s
tolerance, whatever BLAS kernel the machine selects; a failure names the first field that
moved (day, vehicle, field, both values). Determinism is tested apart: the same code on one
machine gives the same run bit for bit, in one process and in a fresh one.

A change in behaviour that is meant re-writes the references in the same commit, with the
reason in its message: ``python -m tests.sim.test_golden --write``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim import reference
from sim.config import RunConfig
from sim.engine import run
from sim.presets import preset
from sim.results import to_dict

DATA = Path(__file__).resolve().parents[1] / "data" / "golden"
CASES = {"small_2d": ("small", 2), "paper_3d": ("paper", 3)}


def case_config(name: str) -> RunConfig:
    preset_name, days = CASES[name]
    return preset(preset_name).with_overrides(days=days)


def result_digest(result: dict) -> str:
    """sha256 of a run's plain results without its wall times: for determinism on one
    machine only (it moves with the BLAS kernel)."""
    result = dict(result)
    result.pop("timing")
    result["days"] = [{k: v for k, v in d.items() if k != "planning_s"} for d in result["days"]]
    return hashlib.sha256(json.dumps(result, sort_keys=True).encode()).hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_preset_reproduces_its_reference_result(name: str) -> None:
    expected = reference.load(DATA / f"{name}.json.gz")
    diffs = reference.differences(expected, reference.of_run(run(case_config(name))))
    assert not diffs, f"{name}: {len(diffs)}+ fields moved, first: {diffs[0]}\n" + "\n".join(
        map(str, diffs[1:])
    )


def test_the_same_run_twice_in_one_process_is_the_same_bit_for_bit() -> None:
    cfg = case_config("small_2d")
    assert result_digest(to_dict(run(cfg))) == result_digest(to_dict(run(cfg)))


def test_a_fresh_process_and_the_interpreted_router_give_the_same_run_bit_for_bit() -> None:
    """Compiled and interpreted label loops (planners/native.py), this process and a fresh
    one: one run. The interpreted run is a process of its own, as the choice is made at
    import."""
    code = (
        "from sim.engine import run; from sim.results import to_dict; "
        "from tests.sim.test_golden import result_digest, case_config; "
        "import planners.routing as r, planners.labels as pl; assert r._ops is pl; "
        "print(result_digest(to_dict(run(case_config('small_2d')))))"
    )
    env = {**os.environ, "HIERCTL_COMPILED": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == result_digest(to_dict(run(case_config("small_2d"))))


def main(argv: list[str]) -> None:
    if argv != ["--write"]:
        raise SystemExit("usage: python -m tests.sim.test_golden --write")
    DATA.mkdir(parents=True, exist_ok=True)
    for name in sorted(CASES):
        path = DATA / f"{name}.json.gz"
        reference.save(reference.of_run(run(case_config(name))), path)
        print(f"wrote {path} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    main(sys.argv[1:])
