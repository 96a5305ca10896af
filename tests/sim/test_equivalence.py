"""sim.equivalence on hand-computed tables: per-world paired differences, Student-t
intervals over worlds, TOST at the margin, pairing and what cannot be paired."""

from __future__ import annotations

import math

import pytest
from scipy import stats as sps

from sim.equivalence import METRIC_NAMES, compare, pair_rows, paired_interval, summary_lines

DAYS = 20


def row(seed: int, served: float, *, p_e: float = 0.5, replan: str = "never",
        failures: tuple[int, ...] = (), strands: tuple[int, ...] = (), status: str = "succeeded",
        fallbacks: int | None = 0) -> dict:  # fmt: skip
    """A study-table row: ``served`` customers every day, a failed vehicle on each day in
    ``failures`` (and out of charge on each in ``strands``)."""
    fail = [sum(d + 1 == f for f in failures) for d in range(DAYS)]
    strand = [sum(d + 1 == f for f in strands) for d in range(DAYS)]
    level0 = None if fallbacks is None else {"arrivals_below_beyond_tol": 0,
                                             "time_rises_same_model": 0,
                                             "lmpc_fallbacks": fallbacks}  # fmt: skip
    return {"population": "all", "seed": seed, "p_e": p_e, "replan": replan, "status": status,
            "n_vehicles": 2, "served_per_day": [served] * DAYS, "planned_per_day": [12] * DAYS,
            "failures_per_day": fail, "strands_per_day": strand, "level0": level0}  # fmt: skip


def test_a_study_against_itself_is_equivalent_with_every_difference_zero() -> None:
    a = [row(s, 10 + s, failures=(s + 3,), strands=(s + 3,)) for s in range(5)]
    res = compare(a, [dict(r) for r in a])
    assert res["equivalent"] and res["n_pairs"] == 5 and res["n_worlds"] == 5
    for name in METRIC_NAMES:
        m = res["metrics"][name]
        assert (m["mean"], m["lo"], m["hi"], m["p_tost"]) == (0.0, 0.0, 0.0, 0.0), name


def test_interval_and_tost_by_hand() -> None:
    # differences 0, 1, 2: mean 1, sd 1, se 1/√3, t(0.975, 2) = 4.302653
    r = paired_interval([0.0, 1.0, 2.0], margin=5.0)
    se = 1 / math.sqrt(3)
    assert r["mean"] == 1.0 and r["sd"] == pytest.approx(1.0)
    assert (r["lo"], r["hi"]) == pytest.approx((1 - 4.302653 * se, 1 + 4.302653 * se))
    # TOST: max(P(T > (1 + 5)/se), P(T < (1 − 5)/se)) with 2 degrees of freedom
    p = max(sps.t.sf(6 / se, 2), sps.t.cdf(-4 / se, 2))
    assert r["p_tost"] == pytest.approx(p) and p == pytest.approx(0.0101, abs=1e-4)
    assert r["equivalent"] and not r["different"]
    narrow = paired_interval([0.0, 1.0, 2.0], margin=0.25)
    assert narrow["p_tost"] == pytest.approx(sps.t.cdf(0.75 / se, 2)) and not narrow["equivalent"]
    # detectable at 80 % power: (t(0.975, 2) + t(0.8, 2)) · se
    assert r["detectable"] == pytest.approx((4.302653 + 1.060660) * se, rel=1e-5)
    # a shift with no spread: the interval is the point; TOST by the mean alone
    assert paired_interval([0.3, 0.3], margin=0.25)["equivalent"] is False
    assert paired_interval([0.2, 0.2], margin=0.25)["equivalent"] is True
    assert paired_interval([1.0], margin=1.0)["equivalent"] is None  # one world decides nothing


def test_the_world_is_the_unit_its_cells_are_averaged_first() -> None:
    # world 0: two cells, served differences 1 and 3 (mean 2); world 1: one cell, 0
    a = [row(0, 11), row(0, 13, replan="on_divergence"), row(1, 10)]
    b = [row(0, 10), row(0, 10, replan="on_divergence"), row(1, 10)]
    m = compare(a, b)["metrics"]["served_per_day"]
    assert m["n_worlds"] == 2 and m["cells"] == 3
    assert m["mean"] == 1.0 and m["sd"] == pytest.approx(math.sqrt(2))
    assert m["by_cell_group"] == {"P_E 0.5 never": {"n": 2, "mean": 0.5},
                                  "P_E 0.5 on_divergence": {"n": 1, "mean": 3.0}}  # fmt: skip


def test_failure_metrics_by_hand() -> None:
    # A fails one vehicle on day 5 in every world (2.5 % of 40 vehicle-days), out of charge;
    # B never: failed vehicle-days +2.5 points, out of charge ≤ 14 d +100 points, first
    # failure day 5 against 21 (none: days + 1)
    a = [row(s, 10, failures=(5,), strands=(5,)) for s in range(4)]
    b = [row(s, 10) for s in range(4)]
    res = compare(a, b)
    m = res["metrics"]
    assert m["failed_vehicle_days"]["mean"] == pytest.approx(2.5)
    assert m["out_of_charge_14"]["mean"] == 100.0
    assert m["first_failure_day"]["mean"] == 5 - (DAYS + 1)
    assert not res["equivalent"]
    assert set(res["not_equivalent_on"]) == {"failed_vehicle_days", "out_of_charge_14",
                                            "first_failure_day"}  # fmt: skip
    assert m["served_per_day"]["equivalent"]


def test_unpaired_and_unfinished_cells_are_reported_not_dropped() -> None:
    a = [row(0, 10), row(1, 10), row(2, 10), row(3, 10, status="failed")]
    b = [row(0, 10), row(1, 10), row(3, 10), row(4, 10)]
    res = pair_rows(a, b)
    assert len(res["pairs"]) == 2
    whys = {u["seed"]: u["why"] for u in res["unpaired"]}
    assert whys == {2: "only in A", 3: "unfinished: A failed", 4: "only in B"}
    assert compare(a, b)["unpaired"] == res["unpaired"]


def test_a_metric_without_values_is_not_counted_as_zero() -> None:
    a = [row(s, 10, fallbacks=None) for s in range(3)]  # stored before Level 0's record
    b = [row(s, 10) for s in range(3)]
    res = compare(a, b)
    m = res["metrics"]["level0_lmpc_fallbacks"]
    assert m["n_worlds"] == 0 and m["cells_without_value"] == 3 and not m["applicable"]
    # too short for the 14-day check: not applicable, out of the verdict
    short = [{**r, "strands_per_day": r["strands_per_day"][:2], "failures_per_day": [0, 0],
              "served_per_day": [10, 10], "planned_per_day": [12, 12]} for r in b]  # fmt: skip
    res = compare(short, short)
    assert not res["metrics"]["out_of_charge_14"]["applicable"] and res["equivalent"]
    line = next(x for x in summary_lines(res) if x.startswith("worlds out of charge"))
    assert line.endswith("n/a (runs too short)")
    assert summary_lines(res)[-1] == "verdict: EQUIVALENT on every metric"


def test_margins_are_checked_and_override_the_defaults() -> None:
    a = [row(s, 10.3 + 0.01 * s) for s in range(4)]
    b = [row(s, 10.0) for s in range(4)]
    assert not compare(a, b)["metrics"]["served_per_day"]["equivalent"]  # ±0.25
    assert compare(a, b, margins={"served_per_day": 0.5})["metrics"]["served_per_day"]["equivalent"]
    with pytest.raises(ValueError, match="unknown metric"):
        compare(a, b, margins={"speed": 1.0})
    with pytest.raises(ValueError, match="positive"):
        compare(a, b, margins={"served_per_day": 0.0})
    with pytest.raises(ValueError, match="twice"):
        compare(a + a[:1], b)
