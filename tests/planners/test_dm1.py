"""DM1: every plan feasible under its bounds (independent evaluator), re-plans, unservable."""

from __future__ import annotations

import numpy as np
import pytest

from planners.dm1 import DecisionMaker1
from planners.instances import random_instance
from planners.problem import ProblemData
from planners.route_eval import evaluate_plan
from planners.routing import route_group, work_budget
from planners.settings import Level1Settings
from planners.signals import EdgeBounds, VehicleState


@pytest.mark.parametrize("bounds", ["prior", "tight"])
@pytest.mark.parametrize("policy", ["lazy", "eager"])
def test_plans_feasible_under_their_bounds(bounds: str, policy: str) -> None:
    dm = DecisionMaker1(Level1Settings(charge_policy=policy))
    for seed in range(3):
        problem, _ = random_instance(seed, n_customers=12, bounds=bounds, time_limit=80.0)
        plan = dm.plan(problem)
        served = [c for p in plan.plans for c in p.served]
        assert len(served) == len(set(served))
        assert sorted(served + list(plan.unserved)) == list(problem.customers)
        for p in plan.plans:
            ev = evaluate_plan(problem, p)
            assert ev.feasible, ev.violations
            # π1 reports the evaluator's SOC and time at each node.
            assert [s.soc_ref for s in p.stops] == pytest.approx(list(ev.arrival_soc))
            assert [s.k_ref for s in p.stops] == pytest.approx(list(ev.arrival_time))
            assert p.stops[0].node == problem.depot and p.stops[-1].node == problem.depot


def test_model_upper_bounds_are_the_planning_weights() -> None:
    problem, _ = random_instance(3, n_customers=8, bounds="tight", time_limit=60.0)
    n = problem.n_nodes
    model = EdgeBounds(
        time_lo=np.zeros((n, n)),
        time_hi=2.0 * problem.time,
        energy_lo=np.zeros((n, n)),
        energy_hi=1.5 * problem.energy,
        counts=np.zeros((n, n)),
    )
    dm = DecisionMaker1()
    loose = dm.plan(problem, model=model)
    weighted = problem.with_weights(*model.upper())
    for p in loose.plans:
        assert evaluate_plan(weighted, p).feasible
    assert loose.n_served <= dm.plan(problem).n_served


def test_replan_from_current_state_over_remaining_customers() -> None:
    problem, _ = random_instance(4, n_customers=10, bounds="tight", time_limit=80.0)
    dm = DecisionMaker1()
    plan = dm.plan(problem).plans[0]
    mid = plan.stops[2]
    remaining = [c for c in plan.served if c not in plan.nodes[:3]]
    # The vehicle arrives later and emptier than planned.
    state = VehicleState(0, mid.node, mid.soc_ref - 10.0, mid.k_ref + 5.0)
    new = dm.replan(problem, state, remaining)
    assert new.stops[0].node == mid.node
    assert new.stops[0].soc_ref == state.soc and new.stops[0].k_ref == state.time
    assert set(new.served) <= set(remaining)
    assert evaluate_plan(problem, new).feasible


def test_unservable_customer_is_reported_not_planned() -> None:
    problem, _ = random_instance(5, n_customers=6, bounds="tight", time_limit=60.0)
    t, e = problem.time.copy(), problem.energy.copy()
    far = problem.customers[0]
    t[far, :] = t[:, far] = 1e4  # cannot be reached within the day
    np.fill_diagonal(t, 0.0)
    p2 = problem.with_weights(t, e)
    plan = DecisionMaker1().plan(p2)
    assert plan.unservable == (far,)
    assert far not in [c for p in plan.plans for c in p.served]


def test_bad_states() -> None:
    problem, _ = random_instance(0, n_customers=4)
    with pytest.raises(ValueError, match="states"):
        DecisionMaker1().plan(problem, states=[VehicleState(0, 0, 100.0, 0.0)])


def test_deterministic() -> None:
    problem, _ = random_instance(6, n_customers=14, time_limit=80.0)
    a, b = DecisionMaker1().plan(problem), DecisionMaker1().plan(problem)
    assert [p.stops for p in a.plans] == [p.stops for p in b.plans]


def test_single_vehicle_fleet_gets_everything_in_one_group() -> None:
    problem, _ = random_instance(7, n_customers=6, fleet_size=1, bounds="tight", time_limit=1e3)
    plan = DecisionMaker1().plan(problem)
    assert isinstance(problem, ProblemData)
    assert plan.n_served == 6 and len(plan.plans) == 1


def _rescue_problem(time_limit: float) -> ProblemData:
    """Depot 0, customers 1 and 2, chargers 3 (10 away from 1) and 4 (30 away)."""
    kinds = ("depot", "customer", "customer", "charger", "charger")
    energy = {(0, 1): 60, (0, 2): 30, (0, 3): 50, (0, 4): 40, (1, 2): 40, (1, 3): 10,
              (1, 4): 30, (2, 3): 20, (2, 4): 40, (3, 4): 40}  # fmt: skip
    edges = {ij: (e / 2.0, float(e)) for ij, e in energy.items()}
    return ProblemData.from_edges(kinds, edges, time_limit=time_limit)


def test_replan_with_no_feasible_route_heads_for_the_cheapest_charger() -> None:
    problem = _rescue_problem(time_limit=1000.0)
    # SOC 8 at customer 1: not even charger 3 (bound 10) is within reach under the bounds.
    new = DecisionMaker1().replan(problem, VehicleState(0, 1, 8.0, 0.0), [2])
    assert not new.feasible
    assert new.nodes == (1, 3, 2, 0)  # not the direct way home (60 > 8: certain to strand)
    at3 = new.stops[1]
    assert at3.soc_ref == pytest.approx(-2.0)
    assert at3.soc_ref + at3.charge_time * problem.charge_rate == pytest.approx(100.0)
    assert new.served == (2,)
    assert [s.soc_ref for s in new.stops[2:]] == pytest.approx([80.0, 50.0])


def test_replan_late_but_within_charge_goes_straight_home() -> None:
    problem = _rescue_problem(time_limit=20.0)
    new = DecisionMaker1().replan(problem, VehicleState(0, 2, 50.0, 15.0), [1])
    assert not new.feasible and new.nodes == (2, 0) and new.served == ()


def test_rescue_keeps_the_plan_in_force_when_it_falls_short_the_least() -> None:
    # Depot 0, customers 1 and 2, charger 3. At customer 1 with SOC 20 nothing is feasible
    # under the bounds: home is 25, the charger 23, the planned rest 1 → 2 → 0 is 10 + 11.
    kinds = ("depot", "customer", "customer", "charger")
    energy = {(0, 1): 25, (0, 2): 11, (0, 3): 40, (1, 2): 10, (1, 3): 23, (2, 3): 30}
    problem = ProblemData.from_edges(kinds, {ij: (e / 2.0, float(e)) for ij, e in energy.items()})
    state = VehicleState(0, 1, 20.0, 0.0)
    dm1 = DecisionMaker1()
    kept = dm1.replan(problem, state, [2], plan_rest=(1, 2, 0))
    assert not kept.feasible
    assert kept.nodes == (1, 2, 0) and kept.served == (2,)
    assert min(s.soc_ref for s in kept.stops) == pytest.approx(-1.0)
    # without the plan in force the rescue is the charger (short by 3), never home (by 5)
    alone = dm1.replan(problem, state, [2])
    assert alone.nodes[:2] == (1, 3) and alone.stops[1].soc_ref == pytest.approx(-3.0)
    # a plan in force that falls shorter than the charger is not kept
    worse = dm1.replan(problem, VehicleState(0, 1, 20.0, 0.0), [2], plan_rest=(1, 0))
    assert worse.nodes[:2] == (1, 3)


def test_improvement_budget_counts_labels_and_more_work_serves_more() -> None:
    problem, _ = random_instance(4, n_customers=12, bounds="prior", time_limit=80.0)
    served = []
    for budget in (0, 2_000, 200_000):
        plan = DecisionMaker1(Level1Settings(improvement_budget=budget)).plan(problem)
        served.append(plan.n_served)
        again = DecisionMaker1(Level1Settings(improvement_budget=budget)).plan(problem)
        assert again == plan  # a work count, not a clock: the same plan every time
    # this instance needs moves (the clustering alone serves 9), and more work finds more
    assert served[0] < served[1] < served[2]
    route = route_group(problem, list(problem.customers[:6]))
    assert route.work > 0


def test_the_improvement_stops_at_the_work_budgets_deadline(monkeypatch) -> None:
    """Past the deadline of a router work budget DM1 re-solves no group: its plan is the
    clustering's routes (each a cut search); without a deadline, the plan as before."""
    problem, _ = random_instance(4, n_customers=12, bounds="prior", time_limit=80.0)
    dm = DecisionMaker1(Level1Settings(improvement_budget=200_000))
    searches: list[int] = []

    def counted(*args, **kwargs):
        searches.append(1)
        return route_group(*args, **kwargs)

    monkeypatch.setattr("planners.dm1.route_group", counted)
    free = dm.plan(problem)
    improved = len(searches)
    with work_budget(labels=10**9) as no_deadline:
        assert dm.plan(problem) == free and no_deadline.reached is None
    searches.clear()
    with work_budget(seconds=0.0) as late:
        cut = dm.plan(problem)
    assert late.reached == "seconds"
    assert len(searches) == problem.fleet_size < improved  # one search per vehicle, no more
    assert all(evaluate_plan(problem, p).feasible for p in cut.plans)
    assert cut.n_served < free.n_served  # this instance needs the moves (test above)


def _bounds(problem: ProblemData, lo: float) -> EdgeBounds:
    """SA1's model with every edge learned: upper bounds = the problem's weights, lower
    bounds = ``lo`` × those."""
    n = problem.n_nodes
    return EdgeBounds(lo * problem.time, problem.time.copy(), lo * problem.energy,
                      problem.energy.copy(), np.full((n, n), 5))  # fmt: skip


def test_rescue_keeps_a_plan_still_expected_to_succeed_over_a_way_out_certain_to_be_late() -> None:
    """At customer 1 with SOC 24 the plan in force 1 → 2 → 0 falls short by 1 under the upper
    bounds, but not under the expected ones (the middle of SA1's bounds); the charger is
    within reach, but its full charge makes the vehicle late even at expected times."""
    kinds = ("depot", "customer", "customer", "charger")
    energy = {(0, 1): 25, (0, 2): 15, (0, 3): 40, (1, 2): 10, (1, 3): 10, (2, 3): 30}
    edges = {ij: (e / 2.0, float(e)) for ij, e in energy.items()}
    problem = ProblemData.from_edges(kinds, edges, time_limit=30.0)
    state = VehicleState(0, 1, 24.0, 0.0)
    dm1 = DecisionMaker1()
    # the bounds alone (no model): the way that falls short the least, the charger
    alone = dm1.replan(problem, state, [2], plan_rest=(1, 2, 0))
    assert not alone.feasible and alone.nodes[:2] == (1, 3)
    assert alone.stops[-1].k_ref > problem.time_limit
    kept = dm1.replan(problem, state, [2], _bounds(problem, 0.7), plan_rest=(1, 2, 0))
    assert not kept.feasible and kept.nodes == (1, 2, 0) and kept.served == (2,)
    assert min(s.soc_ref for s in kept.stops) == pytest.approx(-1.0)  # under the upper bounds
    # nothing expected to succeed (lower = upper): the old rule, the charger
    tight = dm1.replan(problem, state, [2], _bounds(problem, 1.0), plan_rest=(1, 2, 0))
    assert tight.nodes[:2] == (1, 3)


def test_rescue_at_a_charger_charges_what_the_way_home_needs() -> None:
    """At charger 3 with SOC 10 the depot is 40 away: 10 s at 3 /s, then home (late)."""
    kinds = ("depot", "customer", "customer", "charger")
    energy = {(0, 1): 25, (0, 2): 15, (0, 3): 40, (1, 2): 10, (1, 3): 10, (2, 3): 30}
    edges = {ij: (e / 2.0, float(e)) for ij, e in energy.items()}
    problem = ProblemData.from_edges(kinds, edges, time_limit=25.0)
    new = DecisionMaker1().replan(problem, VehicleState(0, 3, 10.0, 0.0), [2])
    assert not new.feasible and new.nodes == (3, 0)
    assert new.stops[0].charge_time == pytest.approx(10.0)  # not the 30 s of a full charge
    assert new.stops[-1].soc_ref == pytest.approx(0.0)
