"""A stored reference result (as do-mpc keeps reference results): the `small` preset, 2 days,
seed 0. Every number of results.json but the wall times is hashed; a change in any of them,
meant or not, fails here. A change in behaviour that is meant updates GOLDEN in the same
commit, with the reason in its message.
"""

from __future__ import annotations

import hashlib
import json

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
