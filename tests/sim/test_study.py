"""The study's statistics against numbers computed by hand, and analyse on a fixed table."""

from __future__ import annotations

import json
import math

import pytest

from sim.findings import RunOutline
from sim.study import (
    StudyRun,
    analyse,
    clustered_rate,
    exact_paired_binary,
    mean_band,
    paired_test,
    summary_lines,
    wilson,
)


def test_wilson_by_hand() -> None:
    # p = 0.3, z² = 3.841459: centre (0.3 + 0.192073) / 1.384146 = 0.355512, half-width
    # 1.959964 · √(0.021 + 0.009604) / 1.384146 = 0.247717
    lo, hi = wilson(3, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.1078, 0.6032)
    # k = 1, n = 56: centre 0.048808, half-width 0.045649
    assert round(wilson(1, 56)[1], 4) == 0.0945
    # k = 0: exactly 0 below and z² / (n + z²) above; n = 0 says nothing
    assert wilson(0, 28) == (0.0, pytest.approx(3.841459 / 31.841459))
    assert wilson(28, 28)[1] == 1.0
    assert wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError):
        wilson(3, 2)


def test_mean_band_is_a_student_t_interval() -> None:
    # mean 3, s = √2.5, t(0.975, 4) = 2.776445: half-width 2.776445 · √2.5 / √5 = 1.963243
    b = mean_band([1, 2, 3, 4, 5])
    assert b["n"] == 5 and b["mean"] == 3.0
    assert (round(b["lo"], 4), round(b["hi"], 4)) == (1.0368, 4.9632)
    # one degree of freedom is the Cauchy: t(0.975, 1) = tan(0.475 π) = 12.706205
    two = mean_band([12, 9])
    assert two["hi"] - two["mean"] == pytest.approx(12.706205 * 1.5)
    assert mean_band([7]) == {"mean": 7.0, "lo": 7.0, "hi": 7.0, "n": 1}
    assert mean_band([]) == {"mean": None, "lo": None, "hi": None, "n": 0}


def test_exact_mcnemar_by_hand() -> None:
    # b = 1, c = 6 discordant worlds, 3 concordant: 2 · (C(7,0) + C(7,1)) / 2⁷ = 16/128
    x = [True] + [False] * 6 + [True, True, False]
    y = [False] + [True] * 6 + [True, True, False]
    assert exact_paired_binary(x, y) == {"n": 10, "x_only": 1, "y_only": 6, "p": 0.125}
    assert exact_paired_binary([True, False], [True, False])["p"] == 1.0  # no discordant pair
    assert exact_paired_binary([True], [False])["p"] == 1.0  # 2 · ½, capped
    with pytest.raises(ValueError):
        exact_paired_binary([True], [])


def test_wilcoxon_by_enumeration() -> None:
    # differences -1, 2, 3, 4, 5 (ranks 1..5, no ties): W- = 1. Of the 2⁵ = 32 sign patterns,
    # W- ≤ 1 in 2 ({}, {1}), and W+ ≤ 1 in 2: p = 4/32
    t = paired_test([1, 5, 6, 8, 10], [2, 3, 3, 4, 5])
    assert t == {"n": 5, "mean_x": 6.0, "mean_y": 3.4, "mean_diff": 2.6, "statistic": 1.0,
                 "p": 0.125}  # fmt: skip
    # a zero difference is dropped: -1, 2, 0 → ranks 1, 2; W- = 1 of 4 patterns: p = 2 · 2/4
    assert paired_test([0, 2, 5], [1, 0, 5])["p"] == 1.0
    # all differences zero: nothing to rank
    same = {"n": 2, "mean_x": 3.5, "mean_y": 3.5, "mean_diff": 0.0, "statistic": None, "p": 1.0}
    assert paired_test([3, 4], [3, 4]) == same
    assert paired_test([], [])["p"] is None
    with pytest.raises(ValueError):
        paired_test([1], [1, 2])


DAYS, VEHICLES = 14, 2  # 28 vehicle-days per run


def _outline(planned: list[int], strands=(), late=(), day1=(6, 6)) -> RunOutline:
    """One vehicle out of charge on each day in ``strands``, one late on each in ``late``
    (a day may be named twice: two vehicles); served = planned less 4 on a failing day."""
    st = [sum(d + 1 == s for s in strands) for d in range(len(planned))]
    fl = [st[d] + sum(d + 1 == x for x in late) for d in range(len(planned))]
    served = [p - 4 * (f > 0) for p, f in zip(planned, fl, strict=True)]
    return RunOutline(planned, list(day1), st, fl, served)


RISING_05 = [12, 14] + [16] * 12  # Σ days 2–7 = 94, total 218
RISING_095 = [12, 12, 13, 13] + [14] * 10  # Σ days 2–7 = 80, total 190
SLOW_05 = [12] + [13] * 13  # Σ days 2–7 = 78, total 181


def _table() -> list[StudyRun]:
    def r(seed, p_e, replan, outline, population="all"):
        return StudyRun(seed, p_e, replan, population, outline, VEHICLES)

    return [
        # seed 0: 0.95 flat and safe so far, 0.5 rises and runs out of charge on day 8
        r(0, 0.95, "never", _outline([12] * DAYS)),
        r(0, 0.5, "never", _outline(RISING_05, strands=(8,), late=(10,))),
        r(0, 0.5, "on_divergence", _outline(RISING_05, late=(10,))),
        # seed 1: 0.95 rises faster than 0.5 and strands on day 3; 0.5 late on days 5, 6, 6
        r(1, 0.95, "never", _outline(RISING_095, strands=(3,), day1=(6, 8))),
        r(1, 0.5, "never", _outline(SLOW_05, late=(5, 6, 6))),
        r(1, 0.5, "on_divergence", _outline(SLOW_05, late=(6,))),
        # seed 2 only at 0.5 never: in its cell, in no pair
        r(2, 0.5, "never", _outline([12] * DAYS)),
        # one world resampled: a population of its own
        r(0, 0.95, "never", _outline([12] * DAYS), population="conditioned"),
    ]


def _rate(k: int, n: int) -> dict:
    lo, hi = wilson(k, n)
    return {"k": k, "n": n, "rate": k / n if n else None, "lo": lo, "hi": hi}


def test_analyse_a_fixed_table() -> None:
    s = analyse(_table(), max_fail_rate=0.1)
    assert json.loads(json.dumps(s)) == s  # plain JSON data, string keys
    assert s["p_e"] == ["0.5", "0.95"] and s["replan"] == ["never", "on_divergence"]
    assert list(s["populations"]) == ["all", "conditioned"]
    pop = s["populations"]["all"]
    assert pop["n_worlds"] == 3
    assert {pe: list(m) for pe, m in pop["cells"].items()} == {
        "0.5": ["never", "on_divergence"], "0.95": ["never"]}  # fmt: skip

    slow = pop["cells"]["0.95"]["never"]
    assert slow["n_worlds"] == 2 and slow["p_e"] == 0.95
    assert slow["d1"] == _rate(1, 2)  # seed 1 plans 8 for one vehicle
    assert slow["rise"] == _rate(1, 2)  # flat 12 is no rise
    assert slow["safe"] == _rate(0, 1)  # seed 0: no strand in 14 of 20 days is undecided
    assert slow["fail"] == _rate(1, 2)
    assert slow["first_failure_day"] == {"days": {"3": 1}, "none": 1}
    # worlds 0 of 28 and 1 of 28 vehicle-days: p = 1/56, residuals ∓1/2, between-world
    # variance 2·(1/2)/56² against binomial (1/56)(55/56)/56: design effect 56/55
    assert slow["fail_rate"]["k"] == 1 and slow["fail_rate"]["n"] == 56
    assert slow["fail_rate"]["design_effect"] == pytest.approx(56 / 55)
    assert slow["fail_rate"]["n_effective"] == pytest.approx(55)
    lo, hi = wilson(55 / 56, 55)
    assert (slow["fail_rate"]["lo"], slow["fail_rate"]["hi"]) == pytest.approx((lo, hi))
    assert slow["worlds_failing"] == _rate(1, 2)
    assert slow["served_per_day"][0] == {"mean": 12.0, "lo": 12.0, "hi": 12.0, "n": 2}
    day3 = slow["served_per_day"][2]  # 12 and 13 - 4: mean 10.5, s/√n = 1.5
    assert day3["mean"] == 10.5 and day3["hi"] == pytest.approx(10.5 + 12.706205 * 1.5)
    assert slow["planned_per_day"][2]["mean"] == 12.5
    assert len(slow["served_per_day"]) == len(slow["planned_per_day"]) == DAYS
    assert slow["customers_served"]["mean"] == (168 + 186) / 2
    assert slow["served_day_mean"]["mean"] == pytest.approx((12 + 186 / 14) / 2)

    fast = pop["cells"]["0.5"]["never"]
    assert fast["n_worlds"] == 3
    assert fast["d1"] == _rate(3, 3) and fast["rise"] == _rate(2, 3)
    assert fast["safe"] == _rate(0, 1) and fast["fail"] == _rate(1, 3)
    assert fast["first_failure_day"] == {"days": {"5": 1, "8": 1}, "none": 1}
    # worlds 2, 3 and 0 of 28 vehicle-days: p = 5/84, residuals 1/3, 4/3, −5/3 (Σ² 14/3),
    # between-world variance 3/2 · (14/3) / 84² = 7/7056 against (5/84)(79/84)/84:
    # design effect 7 · 84 / 395
    assert fast["fail_rate"]["k"] == 5 and fast["fail_rate"]["n"] == 84
    assert fast["fail_rate"]["design_effect"] == pytest.approx(588 / 395)
    lo, hi = wilson(5 / 84 * 84 * 395 / 588, 84 * 395 / 588)
    assert (fast["fail_rate"]["lo"], fast["fail_rate"]["hi"]) == pytest.approx((lo, hi))
    assert fast["worlds_failing"] == _rate(2, 3)
    assert fast["customers_served"]["mean"] == pytest.approx((210 + 173 + 168) / 3)

    ondiv = pop["cells"]["0.5"]["on_divergence"]
    assert ondiv["fail"] == _rate(0, 2)
    # 1 of 28 in each world: no clustering, the Wilson interval of 56 vehicle-days
    assert ondiv["fail_rate"] == {**_rate(2, 56), "n_worlds": 2, "design_effect": 1.0,
                                  "n_effective": 56.0}  # fmt: skip
    assert ondiv["first_failure_day"] == {"days": {"6": 1, "10": 1}, "none": 0}

    c = pop["comparisons"]
    # seeds 0 and 1 only: 0.5 out of charge by day 14 only in seed 0, 0.95 only in seed 1
    assert c["fail"] == {"never": {"x": "0.5", "y": "0.95", "n": 2, "x_only": 1, "y_only": 1,
                                   "p": 1.0}}  # fmt: skip
    # Σ days 2–7: 94 - 72 = 22 (rank 2), 78 - 80 = -2 (rank 1): W- = 1 of 4 sign patterns
    # with W+ ≥ 2 in 2: p = 2 · 2/4, capped at 1
    assert c["fast"] == {"never": {"x": "0.5", "y": "0.95", "n": 2, "mean_x": 86.0,
                                   "mean_y": 76.0, "mean_diff": 10.0, "statistic": 1.0,
                                   "p": 1.0, "fast": _rate(1, 2)}}  # fmt: skip
    # failed vehicle-days 1 vs 2 and 1 vs 3: both negative, W+ = 0, p = 2 · 1/4
    assert c["ondiv"] == {"0.5": {"x": "on_divergence", "y": "never", "n": 2, "mean_x": 1.0,
                                  "mean_y": 2.5, "mean_diff": -1.5, "statistic": 0.0,
                                  "p": 0.5, "ondiv": _rate(2, 2)}}  # fmt: skip

    # at most 10 %: only 0.95's upper bound (1 of 56 at design effect 56/55: 0.0955) passes;
    # 0.5's is 5 of 84 at 1.49 (0.154)
    rec = pop["recommendation"]
    assert rec["never"]["p_e"] == 0.95 and rec["never"]["customers_served"] == 177.0
    assert rec["never"]["fail_hi"] == pytest.approx(wilson(55 / 56, 55)[1])
    assert rec["never"]["statement"].startswith("never: P_E 0.95 serves the most customers")
    assert rec["on_divergence"] == {
        "p_e": None, "customers_served": None, "fail_hi": None,
        "statement": "on_divergence: no P_E in the study keeps failed vehicle-days at or "
        "under 0.1 at 95 % confidence (lowest upper bound: 0.121 at P_E 0.5)",
    }  # fmt: skip
    # at most 16 %: both pass, 0.5 serves more (183.7 against 177 per run)
    looser = analyse(_table(), max_fail_rate=0.16)["populations"]["all"]["recommendation"]
    assert looser["never"]["p_e"] == 0.5 and looser["on_divergence"]["p_e"] == 0.5

    cond = s["populations"]["conditioned"]
    assert cond["n_worlds"] == 1 and list(cond["cells"]) == ["0.95"]
    assert cond["comparisons"] == {"fail": {}, "fast": {}, "ondiv": {}}  # no 0.5 to compare
    assert cond["cells"]["0.95"]["never"]["fail_rate"] == {
        **_rate(0, 28), "n_worlds": 1, "design_effect": 1.0, "n_effective": 28.0}  # fmt: skip
    assert cond["recommendation"]["never"]["p_e"] is None  # 0 of 28 is still ≤ 12.1 %


def test_analyse_is_plain_data_and_rejects_ambiguous_tables() -> None:
    def walk(x) -> None:
        assert type(x) in (dict, list, str, int, float, bool, type(None)), type(x)
        if isinstance(x, float):
            assert math.isfinite(x)
        for v in x.values() if isinstance(x, dict) else x if isinstance(x, list) else ():
            walk(v)

    walk(analyse(_table(), max_fail_rate=0.1))
    assert analyse(_table())["populations"]["all"]["recommendation"] == {}
    empty = analyse([])
    assert empty["populations"] == {} and empty["p_e"] == []
    run = _table()[0]
    with pytest.raises(ValueError, match="seed 0 twice"):
        analyse([run, run])
    with pytest.raises(ValueError, match="both"):
        analyse([run, StudyRun(1, 0.95 + 1e-9, "never", "all", run.outline, VEHICLES)])
    with pytest.raises(ValueError, match="vehicles"):
        analyse([StudyRun(0, 0.5, "never", "all", _outline([12] * 3, late=(1, 1, 1)), 2)])
    with pytest.raises(ValueError):
        analyse(_table(), max_fail_rate=1.5)


def test_summary_lines() -> None:
    lines = summary_lines(analyse(_table(), max_fail_rate=0.1))
    assert lines[0] == "population all: 3 worlds"
    # served per day 210/14, 173/14, 168/14: mean 13.119, s = 1.639, t(0.975, 2) = 4.3027,
    # half-width 4.071; 1 of 3 out of charge by day 14; 5 of 84 failed vehicle-days, Wilson
    # at 84 / 1.489 effective vehicle-days
    assert lines[1] == (
        "  P_E 0.5 never: 3 worlds, served/day 13.1 [9.0, 17.2], fail ≤14 d 33 % [6, 79], "
        "failed vehicle-days 6.0 % [2.2, 15.4] (design effect 1.5)"
    )
    assert any("exact McNemar, 2 worlds" in line and "p = 1" in line for line in lines)
    assert any(line.startswith("    failed vehicle-days per world, P_E 0.5") and "p = 0.5" in line
               for line in lines)  # fmt: skip
    assert lines[-1].startswith("  recommendation, never: no P_E in the study")
    assert "population conditioned: 1 world" in lines


def test_clustered_rate_is_never_narrower_than_independent_trials() -> None:
    # equal worlds: no clustering beyond the binomial, design effect floored at 1
    even = clustered_rate([1, 1, 1, 1], [10, 10, 10, 10])
    assert even["design_effect"] == 1.0 and (even["lo"], even["hi"]) == wilson(4, 40)
    # all failures in one world: the between-world variance is far above the binomial
    one = clustered_rate([4, 0, 0, 0], [10, 10, 10, 10])
    assert one["rate"] == 0.1 and one["design_effect"] > 3
    assert one["hi"] > wilson(4, 40)[1]
    # nothing failed: the Wilson bound of independent trials (no variance to estimate)
    none = clustered_rate([0, 0], [20, 20])
    assert none["design_effect"] == 1.0 and none["hi"] == wilson(0, 40)[1]
    assert clustered_rate([], [])["rate"] is None
