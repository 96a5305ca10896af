"""DM0's plan cache: a plan solved at one departure, reused at a like one only while it meets
SOC_ref with today's α̂, and only SOC-free optima kept."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.batch import BatchOCP
from controllers.dm0 import DecisionMaker0
from controllers.dynamics import SOC
from controllers.plan_cache import BatchPlanCache, CachedPlan, resimulate_soc
from controllers.settings import Level0Settings

CACHED = Level0Settings(batch_cache=True)
GOAL, ORIGIN = (40.0, 0.0), (0.0, 0.0)


def _start(theta: float = 0.0, y: float = 0.0, soc: float = 90.0) -> np.ndarray:
    return np.array([0.0, y, theta, 0.0, soc])


def _solved(alpha: float = 0.3, soc: float = 90.0) -> dict:
    return BatchOCP(CACHED).solve(_start(soc=soc), 40.0, 8.0, alpha, 50.0)


def test_the_soc_re_simulated_with_the_same_rate_is_the_solve_s_to_the_bit() -> None:
    r = _solved()
    plan = CachedPlan(r["states"], r["inputs"], r["time_continuous"], r["intervals"], False)
    np.testing.assert_array_equal(resimulate_soc(plan, 90.0, 0.3, 0.1), r["states"])
    # another rate and start SOC move the SOC column only
    other = resimulate_soc(plan, 80.0, 0.45, 0.1)
    np.testing.assert_array_equal(other[:, :SOC], r["states"][:, :SOC])
    path = float(np.sum(r["states"][:-1, 3]) * 0.1)
    assert other[-1, SOC] == pytest.approx(80.0 - 0.45 * path, abs=1e-9)


def test_a_plan_is_kept_only_as_a_soc_free_optimum() -> None:
    cache = BatchPlanCache(0.1, 0.01, 0.2, 0.05)
    r = _solved()  # ends at ~78 SOC-%, far above 50: the SOC row was inactive
    plan = CachedPlan(r["states"], r["inputs"], r["time_continuous"], r["intervals"], False)
    assert cache.keep("e", 8.0, plan, soc_ref=50.0, relaxed=False)
    # the same plan against a SOC_ref it just meets: its row was active, not kept
    assert not cache.keep("e", 8.0, plan, soc_ref=float(r["states"][-1, SOC]), relaxed=False)
    # solved without the row: kept whatever SOC_ref was
    assert cache.keep("e", 8.0, plan, soc_ref=99.0, relaxed=True)
    assert len(cache) == 2


def test_a_lookup_hits_within_the_pose_tolerances_and_while_soc_ref_holds() -> None:
    cache = BatchPlanCache(0.1, 0.01, 0.2, 0.05)
    r = _solved()
    plan = CachedPlan(r["states"], r["inputs"], r["time_continuous"], r["intervals"], False)
    cache.keep("e", 8.0, plan, soc_ref=50.0, relaxed=False)
    edge_x0 = r["states"][0].copy()
    assert cache.lookup("e", edge_x0, 8.0, 0.3, 50.0, 0.0) is not None
    near = edge_x0 + np.array([0.1, 0.1, 0.009, 0.04, -5.0])
    hit = cache.lookup("e", near, 8.0, 0.3, 50.0, 0.0)
    assert hit is not None and hit[1][0, SOC] == pytest.approx(85.0)
    for moved in ([0.0, 0.0, 0.011, 0.0, 0.0], [0.0, 0.21, 0.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 0.06, 0.0]):  # fmt: skip
        assert cache.lookup("e", edge_x0 + np.array(moved), 8.0, 0.3, 50.0, 0.0) is None, moved
    assert cache.lookup("other", edge_x0, 8.0, 0.3, 50.0, 0.0) is None
    assert cache.lookup("e", edge_x0, 6.0, 0.3, 50.0, 0.0) is None  # another speed limit
    # a rate at which the plan falls short of SOC_ref: a miss (the problem is solved)
    assert cache.lookup("e", edge_x0, 8.0, 1.1, 50.0, 0.0) is None
    assert (cache.hits, cache.misses) == (2, 6)


def test_dm0_reuses_a_plan_at_a_like_departure_and_solves_when_soc_ref_fails() -> None:
    dm0 = DecisionMaker0(CACHED)
    first = dm0.begin_edge("e", _start(), GOAL, 50.0, None, 8.0, 0.3, ORIGIN)
    dm0.close_edge()
    again = dm0.begin_edge("e", _start(y=0.05, soc=85.0), GOAL, 50.0, None, 8.0, 0.35, ORIGIN)
    dm0.close_edge()
    assert not first.cached and again.cached
    # the first plan itself (from y = 0, not 0.05: within the tolerance), its SOC stepped anew
    np.testing.assert_array_equal(again.states[:, :SOC], first.states[:, :SOC])
    assert again.time_continuous == first.time_continuous and again.steps == first.steps
    assert again.states[0, SOC] == 85.0 and not again.soc_violated
    # the same pose, but SOC_ref out of the plan's reach at today's rate: solved
    tight = dm0.begin_edge("e", _start(soc=70.0), GOAL, 60.0, None, 8.0, 0.3)
    dm0.close_edge()
    assert not tight.cached
    # a re-plan of an edge begun (departure=False) is always solved
    replan = dm0.begin_edge("e", _start(), GOAL, 50.0, None, 8.0, 0.3, departure=False)
    assert not replan.cached


def test_without_the_setting_every_plan_is_solved() -> None:
    dm0 = DecisionMaker0(Level0Settings(batch_cache=False))
    for _ in range(2):
        plan = dm0.begin_edge("e", _start(), GOAL, 50.0, None, 8.0, 0.3)
        dm0.close_edge()
        assert not plan.cached
    assert len(dm0.plan_cache) == 0
