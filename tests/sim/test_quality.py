"""sim.quality: Level 0's record per day on a real run, and the run totals paired by hand."""

from __future__ import annotations

import json

from sim.engine import run
from sim.presets import preset
from sim.quality import day_quality_of, run_quality


def _day(drives: list[list[float]], **counts: int) -> dict:
    base = dict.fromkeys(
        ("arrivals_checked", "arrivals_below", "arrivals_below_alpha_above",
         "arrivals_below_beyond_tol", "lmpc_fallbacks", "restarts", "soc_relaxed"), 0
    )  # fmt: skip
    return {**base, **counts, "dt": 0.1, "worst_shortfall": 0.0, "drives": drives}


def test_repeated_traversals_pair_across_days_by_vehicle_predecessor_and_edge() -> None:
    days = [
        _day([[0, -1, 0, 3, 20.0, 0.3, 50.0], [0, 0, 3, 5, 12.0, 0.3, 40.0]], lmpc_fallbacks=2),
        # the same drives: 0 → 3 two steps slower with α̂ unchanged (a rise), 3 → 5 faster
        _day(
            [
                [0, -1, 0, 3, 20.2, 0.3, 50.0],
                [0, 0, 3, 5, 11.9, 0.3, 40.0],
                [1, -1, 0, 3, 30.0, 0.3, 50.0],
            ],
            arrivals_below_beyond_tol=1,
        ),
        # α̂ changed: a rise, but not with the same model; one step slower is no rise
        _day([[0, -1, 0, 3, 25.0, 0.35, 50.0], [0, 0, 3, 5, 12.0, 0.3, 40.0]]),
    ]
    q = run_quality(days)
    assert q["repeated_traversals"] == 4  # vehicle 1's first drive has no predecessor run
    assert q["time_rises"] == 2 and q["repeated_same_model"] == 3
    assert q["time_rises_same_model"] == 1
    assert q["lmpc_fallbacks"] == 2 and q["arrivals_below_beyond_tol"] == 1


def test_a_real_days_record_is_plain_data_and_counts_its_traversals() -> None:
    cfg = preset("small").with_overrides(days=2)
    res = run(cfg)
    records = [day_quality_of(d, cfg) for d in res.days]
    assert json.loads(json.dumps(records)) == records  # stored as JSON as it is
    for d, q in zip(res.days, records, strict=True):
        trs = [t for v in d.vehicles for t in v.traversals]
        assert q["lmpc_fallbacks"] == sum(t.fallbacks for t in trs)
        assert len(q["drives"]) == sum(t.arrived and not t.soc_violated and not t.restarts
                                       for t in trs)  # fmt: skip
        visits = sum(len(v.visits) - 1 for v in d.vehicles)
        assert 0 < q["arrivals_checked"] <= visits
        assert q["arrivals_below_beyond_tol"] <= q["arrivals_below"] <= q["arrivals_checked"]
    total = run_quality(records)
    assert total["repeated_traversals"] > 0  # day 2 drives day 1's edges again
    assert total["time_rises_same_model"] == 0
