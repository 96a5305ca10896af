"""DM1's unservable set: a certificate over walks, never the single-customer round trip."""

from __future__ import annotations

import itertools

import numpy as np

from planners.dm1 import DecisionMaker1
from planners.instances import skewed_instance
from planners.problem import ProblemData
from planners.reach import unservable_customers
from planners.route_eval import evaluate_plan, evaluate_route
from planners.routing import distribute_charge


def _detour_only() -> ProblemData:
    # Issue 17's case: customer 1's own round trip takes 20 > 5, but 0-2-1-3-0 takes 4.
    t = np.zeros((4, 4))
    for (i, j), w in {(0, 1): 10, (0, 2): 1, (0, 3): 1, (1, 2): 1, (1, 3): 1, (2, 3): 10}.items():
        t[i, j] = t[j, i] = w
    e = np.ones((4, 4))
    np.fill_diagonal(e, 0.0)
    return ProblemData(
        kinds=("depot", "customer", "customer", "customer"),
        time=t,
        energy=e,
        fleet_size=1,
        time_limit=5.0,
    )


def test_a_customer_reached_only_through_others_is_served() -> None:
    p = _detour_only()
    assert unservable_customers(p) == ()
    plan = DecisionMaker1().plan(p)
    assert plan.unservable == () and plan.unserved == ()
    assert plan.n_served == 3 and plan.total_time == 4.0
    assert evaluate_plan(p, plan.plans[0]).feasible


def test_a_customer_reached_only_through_a_cheaper_detour_in_energy_is_served() -> None:
    # Energy, not time: the direct edge 0-1 costs 60 of a 100 % battery each way, the
    # detour through customer 2 costs 20 + 20.
    e = np.array([[0, 60, 20], [60, 0, 20], [20, 20, 0]], float)
    p = ProblemData(
        kinds=("depot", "customer", "customer"), time=np.ones((3, 3)), energy=e, fleet_size=1
    )
    assert unservable_customers(p) == ()
    assert DecisionMaker1().plan(p).n_served == 2


def test_a_customer_beyond_every_charge_is_unservable() -> None:
    # Customer 3 needs 150 % each way from the depot and from the charger.
    e = np.full((5, 5), 500.0)
    np.fill_diagonal(e, 0.0)
    for a, b, w in [(0, 4, 50.0), (4, 1, 40.0), (4, 2, 40.0), (0, 3, 150.0), (4, 3, 150.0)]:
        e[a, b] = e[b, a] = w
    p = ProblemData(
        kinds=("depot", "customer", "customer", "customer", "charger"),
        time=e / 10.0,
        energy=e,
        fleet_size=1,
        time_limit=500.0,
    )
    assert unservable_customers(p) == (3,)  # 1 and 2 only by way of the charger
    assert DecisionMaker1().plan(p).unservable == (3,)


def _route_servable(p: ProblemData) -> set[int]:
    """Customers some feasible route serves: every order of every subset, the chargers in
    any gap (each at most once per gap), minimal charge (planners.routing's model)."""
    out: set[int] = set()
    cust, chargers = list(p.customers), [None, *p.chargers]
    for k in range(1, len(cust) + 1):
        for perm in itertools.permutations(cust, k):
            if set(perm) <= out:
                continue
            for gaps in itertools.product(chargers, repeat=k + 1):
                nodes = [0]
                for g in range(k + 1):
                    if gaps[g] is not None:
                        nodes.append(gaps[g])
                    if g < k:
                        nodes.append(perm[g])
                nodes.append(0)
                ct = distribute_charge(p, nodes, p.battery_capacity)
                if evaluate_route(p, nodes, ct).feasible:
                    out.update(perm)
                    break
    return out


def test_unservable_is_sound_and_tight_against_every_route_on_skewed_instances() -> None:
    tight = certified = 0
    for seed in range(40):
        full = skewed_instance(seed)
        keep = [0, *full.customers[:4], *full.chargers[:1]]  # brute force stays small
        p = ProblemData(
            kinds=tuple(full.kinds[i] for i in keep),
            time=full.time[np.ix_(keep, keep)],
            energy=full.energy[np.ix_(keep, keep)],
            fleet_size=1,
            reserve_soc=full.reserve_soc,
            time_limit=full.time_limit / 2,  # so that some customers are out of reach
        )
        bad = set(unservable_customers(p))
        servable = _route_servable(p)
        assert not bad & servable  # sound: never a customer some route serves
        tight += bad == set(p.customers) - servable
        certified += len(bad)
    assert certified > 0  # the cases include customers truly out of reach
    assert tight >= 38  # walks are routes on nearly all of them
