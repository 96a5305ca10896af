"""A stored reference result (as do-mpc keeps reference results): the `small` preset, 2 days,
seed 0. Every number of results.json but the wall times is hashed; a change in any of them,
meant or not, fails here. A change in behaviour that is meant updates GOLDEN in the same
commit, with the reason in its message.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

from sim.engine import run
from sim.presets import preset
from sim.results import to_dict

# issue 17: the walk-based unservable set and the LMPC's acceleration weight 1e-4; then the
# config's new fields level0.batch_solver (issue 19) and world.layout (issue 20), the numbers
# unchanged
GOLDEN = "62285a318305cda8d319b2a9d74dc302fad4ed1d39c8c68a2665b0300c50dd80"


def result_digest(result: dict) -> str:
    """sha256 of a run's plain results without its wall times (they differ every run)."""
    result = dict(result)
    result.pop("timing")
    result["days"] = [{k: v for k, v in d.items() if k != "planning_s"} for d in result["days"]]
    return hashlib.sha256(json.dumps(result, sort_keys=True).encode()).hexdigest()


def test_the_small_preset_reproduces_its_reference_result() -> None:
    cfg = preset("small").with_overrides(days=2)
    assert result_digest(to_dict(run(cfg))) == GOLDEN


def test_the_interpreted_router_reproduces_it_too() -> None:
    """A compiled and an interpreted run (planners/native.py): the same reference result.
    The interpreted run is a process of its own, since the choice is made at import."""
    code = (
        "from sim.engine import run; from sim.presets import preset; "
        "from sim.results import to_dict; from tests.sim.test_golden import result_digest; "
        "import planners.routing as r, planners.labels as pl; assert r._ops is pl; "
        "print(result_digest(to_dict(run(preset('small').with_overrides(days=2)))))"
    )
    env = {**os.environ, "HIERCTL_COMPILED": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == GOLDEN
