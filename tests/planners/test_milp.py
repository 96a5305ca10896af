"""Fleet MILP: verified optimum, and the DM1 heuristic measured against it."""

from __future__ import annotations

import numpy as np
import pytest

from planners.dm1 import DecisionMaker1
from planners.instances import skewed_instance, small_instance
from planners.milp import solve_fleet_milp
from planners.problem import ProblemData
from planners.route_eval import evaluate_plan, evaluate_route

# bench_level1's 20 small instances but the four whose MILP takes 4–17 s (seeds 0, 2, 12,
# 18): the fast test loop stays fast, the benchmark keeps all 20
QUICK_SEEDS = [s for s in range(20) if s not in (0, 2, 12, 18)]


def test_heuristic_matches_milp_on_small_instances() -> None:
    same, within, charged = 0, 0, 0
    for seed in QUICK_SEEDS:
        problem = small_instance(seed)
        exact = solve_fleet_milp(problem)
        assert exact.optimal
        for r in exact.routes:
            assert evaluate_route(problem, r.nodes, r.charge_times).feasible
        plan = DecisionMaker1().plan(problem)
        for p in plan.plans:
            assert evaluate_plan(problem, p).feasible
        # The MILP is the optimum: the heuristic can never beat it.
        assert plan.n_served <= exact.n_served
        if plan.n_served == exact.n_served:
            same += 1
            assert plan.total_time >= exact.total_time - 1e-6
            within += plan.total_time <= 1.05 * exact.total_time
        charged += any(sum(r.charge_times) > 0 for r in exact.routes)
    assert same >= len(QUICK_SEEDS) - 2
    assert within == same
    assert charged >= 4  # energy binds on a good share of the instances


def test_heuristic_against_milp_on_triangle_violating_instances() -> None:
    # Asymmetric weights, a speed and an α per direction: detours often beat direct edges.
    same = 0
    for seed in range(16):
        problem = skewed_instance(seed)
        exact = solve_fleet_milp(problem)
        assert exact.optimal
        plan = DecisionMaker1().plan(problem)
        assert all(evaluate_plan(problem, p).feasible for p in plan.plans)
        optimum_served = {c for r in exact.routes for c in r.served}
        assert not set(plan.unservable) & optimum_served  # never drops what a plan serves
        assert (plan.n_served, -plan.total_time) <= (exact.n_served, -exact.total_time + 1e-6)
        same += plan.n_served == exact.n_served
    assert same >= 15


def test_milp_on_a_known_case() -> None:
    # Two far customers on opposite sides, one vehicle each is optimal.
    t = np.array([[0, 10, 10, 1], [10, 0, 20, 11], [10, 20, 0, 11], [1, 11, 11, 0]], float)
    p = ProblemData(
        kinds=("depot", "customer", "customer", "charger"),
        time=t,
        energy=3.0 * t,
        fleet_size=2,
        time_limit=25.0,
    )
    res = solve_fleet_milp(p)
    assert res.n_served == 2 and len(res.routes) == 2
    assert res.total_time == pytest.approx(40.0)
