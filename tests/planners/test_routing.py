"""Exact per-group router: brute force agreement, multiple charger visits, charging model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planners.instances import random_instance
from planners.problem import ProblemData
from planners.route_eval import evaluate_route
from planners.routing import distribute_charge, route_group, work_budget


def _brute_force(problem: ProblemData, customers: list[int]) -> tuple[int, float]:
    """All customer orders with the (single) charger optionally in every gap."""
    (ch,) = problem.chargers
    best = (0, float("inf"))
    for k in range(len(customers) + 1):
        for perm in itertools.permutations(customers, k):
            for ins in itertools.product((False, True), repeat=k + 1):
                nodes = [0]
                for gap in range(k + 1):
                    if ins[gap]:
                        nodes.append(ch)
                    if gap < k:
                        nodes.append(perm[gap])
                nodes.append(0)
                charge = distribute_charge(problem, nodes, problem.battery_capacity)
                ev = evaluate_route(problem, nodes, charge)
                if ev.feasible:
                    cand = (k, ev.end_time)
                    if cand[0] > best[0] or (cand[0] == best[0] and cand[1] < best[1]):
                        best = cand
    return best


@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_brute_force(seed: int) -> None:
    # Energy binding: tight bounds, a small battery margin via the reserve.
    problem, _ = random_instance(
        seed,
        n_customers=5,
        n_chargers=1,
        fleet_size=1,
        time_limit=70.0,
        reserve_soc=40.0,
        bounds="prior" if seed % 2 else "tight",
    )
    route = route_group(problem, problem.customers)
    ev = evaluate_route(problem, route.nodes, route.charge_times)
    assert ev.feasible
    served, best_time = _brute_force(problem, list(problem.customers))
    assert len(route.served) == served
    assert route.tour_time == pytest.approx(best_time, abs=1e-6)
    assert ev.end_time == pytest.approx(route.tour_time)


def _star(time_limit: float = 500.0) -> ProblemData:
    # Depot 0, customers 1 2 3, charger 4; 1 and 2 sit beyond the charger, 3 is unreachable.
    e = np.full((5, 5), 500.0)
    np.fill_diagonal(e, 0.0)
    for a, b, w in [(0, 4, 50.0), (4, 1, 40.0), (4, 2, 40.0), (0, 3, 150.0), (4, 3, 150.0)]:
        e[a, b] = e[b, a] = w
    return ProblemData(
        kinds=("depot", "customer", "customer", "customer", "charger"),
        time=e / 10.0,
        energy=e,
        fleet_size=1,
        time_limit=time_limit,
    )


def test_charger_visited_repeatedly_and_minimal_charge() -> None:
    p = _star()
    r = route_group(p, [1, 2])
    assert set(r.served) == {1, 2}
    assert r.nodes.count(4) == 3  # out, between the customers, and back
    travel = sum(p.time[a, b] for a, b in itertools.pairwise(r.nodes))
    # Q = E_route − (SOC0 − reserve) = 260 − 100 at 3 %/s.
    assert sum(r.charge_times) == pytest.approx(160.0 / 3.0)
    assert r.tour_time == pytest.approx(travel + 160.0 / 3.0)
    for policy in ("lazy", "eager"):
        ct = distribute_charge(p, r.nodes, 100.0, policy)
        assert sum(ct) == pytest.approx(160.0 / 3.0)
        assert evaluate_route(p, r.nodes, ct).feasible


def test_time_limit_cuts_customers() -> None:
    # One customer: 18 s travel + 80/3 s charging ≈ 44.7 s; both ≈ 79.3 s.
    tight = _star(time_limit=50.0)
    r = route_group(tight, [1, 2])
    assert len(r.served) == 1
    assert evaluate_route(tight, r.nodes, r.charge_times).feasible


def test_replan_from_mid_route_and_infeasible_start() -> None:
    p = _star()
    r = route_group(p, [2], start_node=1, start_soc=45.0, start_time=30.0)
    ev = evaluate_route(p, r.nodes, r.charge_times, start_soc=45.0, start_time=30.0)
    assert r.served == (2,) and ev.feasible and r.nodes[0] == 1
    stuck = route_group(p, [2], start_node=1, start_soc=10.0, start_time=30.0)
    assert not stuck.feasible and stuck.nodes == (1, 0)
    with pytest.raises(ValueError, match="not a customer"):
        route_group(p, [4])


def test_a_work_budget_stops_the_search_with_a_feasible_best_route() -> None:
    """Within its budget the search is the exact one; past it, the best route it reached
    (then by the beam), feasible, no better than the optimum, marked inexact, and the budget
    says which bound it hit."""
    problem, _ = random_instance(3, n_customers=9, n_chargers=1, fleet_size=1, time_limit=400.0)
    exact = route_group(problem, problem.customers)
    assert exact.exact
    with work_budget(labels=exact.work) as ample:
        same = route_group(problem, problem.customers)
    assert ample.reached is None and same == exact and same.exact
    with work_budget(labels=exact.work // 20) as tight:
        cut = route_group(problem, problem.customers)
    assert tight.reached == "labels" and not cut.exact
    assert cut.feasible and 1 <= len(cut.served) <= len(exact.served)
    # the exact optimum is at least as good (lexicographically: served, then tour time)
    assert (len(cut.served), -cut.tour_time) <= (len(exact.served), -exact.tour_time + 1e-9)
    ev = evaluate_route(problem, cut.nodes, cut.charge_times)
    assert ev.feasible and ev.end_time == pytest.approx(cut.tour_time)
    with work_budget(seconds=0.0) as late:
        cut = route_group(problem, problem.customers)
    assert late.reached == "seconds" and not cut.exact and cut.feasible
    assert route_group(problem, problem.customers).exact  # outside the context: no budget


@pytest.mark.parametrize("seed", range(4))
def test_routes_cut_at_any_budget_are_feasible(seed: int) -> None:
    problem, _ = random_instance(
        seed, n_customers=7, n_chargers=1, fleet_size=1, time_limit=120.0, reserve_soc=20.0
    )
    exact = route_group(problem, problem.customers)
    for labels in (1, 30, 300, exact.work - 1):
        with work_budget(labels=labels):
            cut = route_group(problem, problem.customers)
        assert cut.exact == (labels >= exact.work)
        if cut.feasible:
            ev = evaluate_route(problem, cut.nodes, cut.charge_times)
            assert ev.feasible and ev.end_time == pytest.approx(cut.tour_time)
        best = (len(exact.served), -exact.tour_time + 1e-9)
        assert (len(cut.served), -cut.tour_time) <= best
