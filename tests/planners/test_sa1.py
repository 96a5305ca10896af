"""SA1: learning eq. (pe) from observations, x̂1, π̂1 and the divergence test."""

from __future__ import annotations

import numpy as np
import pytest

from planners.bounds import pe_bounds
from planners.dm1 import DecisionMaker1
from planners.instances import random_instance
from planners.problem import ProblemData
from planners.route_eval import evaluate_plan
from planners.sa1 import SituationalAwareness1
from planners.settings import Level1Settings
from planners.signals import EdgeObservation, Stop, VehiclePlan, VehicleState


def _sa1(n: int = 4, **kw: object) -> SituationalAwareness1:
    return SituationalAwareness1(n, (0.0, 50.0), (0.0, 80.0), Level1Settings(**kw))


def test_model_is_eq_pe_per_edge_undirected() -> None:
    sa = _sa1(p_e=0.5)
    for t, e in [(10.0, 20.0), (12.0, 22.0), (11.0, 25.0)]:
        sa.add_sample(1, 2, t, e)
    sa.add_sample(2, 1, 9.0, 21.0)  # the reverse direction is the same edge
    m = sa.model()
    lo, hi = pe_bounds([10, 12, 11, 9], 0.5, 0.0, 50.0)
    assert (m.time_lo[1, 2], m.time_hi[1, 2]) == pytest.approx((lo, hi))
    assert m.time_hi[2, 1] == m.time_hi[1, 2] and m.counts[2, 1] == 4
    elo, ehi = pe_bounds([20, 22, 25, 21], 0.5, 0.0, 80.0)
    assert (m.energy_lo[1, 2], m.energy_hi[1, 2]) == pytest.approx((elo, ehi))
    assert m.time_hi[0, 3] == 50.0 and m.energy_hi[0, 3] == 80.0  # prior, no samples


def test_directed_option() -> None:
    sa = _sa1(directed=True)
    sa.add_sample(1, 2, 10.0, 20.0)
    sa.add_sample(1, 2, 11.0, 21.0)
    m = sa.model()
    assert m.counts[1, 2] == 2 and m.counts[2, 1] == 0
    assert m.time_hi[2, 1] == 50.0 and m.time_hi[1, 2] < 50.0


@pytest.mark.parametrize("directed", [False, True])
def test_the_running_statistics_give_eq_pe_of_every_edges_samples(directed: bool) -> None:
    """The model keeps count, least and largest sample up to date at every sample: after
    each one, every edge's bounds are eq. (pe) of all its samples so far, bit for bit."""
    rng = np.random.default_rng(3)
    sa = _sa1(n=5, p_e=0.9, directed=directed)
    for _ in range(60):
        i, j = rng.choice(5, size=2, replace=False)
        sa.add_sample(int(i), int(j), float(rng.uniform(1, 40)), float(rng.uniform(1, 70)))
        m = sa.model()
        for a in range(5):
            for b in range(5):
                if a == b:
                    continue
                xs = sa.samples(a, b)
                assert m.counts[a, b] == len(xs)
                if not xs:
                    assert (m.time_hi[a, b], m.energy_hi[a, b]) == (50.0, 80.0)
                    continue
                for q, lo, hi, prior in ((0, m.time_lo, m.time_hi, 50.0),
                                         (1, m.energy_lo, m.energy_hi, 80.0)):  # fmt: skip
                    want = pe_bounds([x[q] for x in xs], 0.9, 0.0, prior)
                    assert (lo[a, b], hi[a, b]) == want


def test_bad_samples_and_priors() -> None:
    sa = _sa1()
    with pytest.raises(ValueError, match=r"edge \(1, 1\)"):
        sa.add_sample(1, 1, 1.0, 1.0)
    with pytest.raises(ValueError, match="must be finite"):
        sa.add_sample(1, 2, float("nan"), 1.0)
    with pytest.raises(ValueError, match="energy_prior"):
        SituationalAwareness1(3, (0.0, 1.0), (5.0, 1.0))


def test_learned_energy_bound_covers_truth_at_rate_p_e() -> None:
    """Whole loop: daily α ~ U(α_min, α_max) on one edge; b̂ ≥ α_max·L in ≈ P_E of runs."""
    rng = np.random.default_rng(3)
    length, runs, days = 40.0, 2000, 6
    for p_e in (0.5, 0.95):
        covered = 0
        for _ in range(runs):
            sa = _sa1(n=2, p_e=p_e)
            a_min, a_max = np.sort(rng.uniform(0.2, 0.5, 2))
            for _ in range(days):
                sa.add_sample(0, 1, 5.0, rng.uniform(a_min, a_max) * length)
            covered += sa.model().energy_hi[0, 1] >= a_max * length
        assert covered / runs == pytest.approx(p_e, abs=4 * np.sqrt(p_e * (1 - p_e) / runs))


def test_state_plan_status_and_divergence() -> None:
    problem, _ = random_instance(2, n_customers=8, bounds="tight", time_limit=80.0)
    n = problem.n_nodes
    sa = SituationalAwareness1(
        n, (np.zeros((n, n)), problem.time), (np.zeros((n, n)), problem.energy)
    )
    plan = DecisionMaker1().plan(problem, model=sa.model())
    sa.start_day([VehicleState(i, 0, 100.0, 0.0) for i in range(2)], plan)
    p0 = plan.plans[0]
    assert evaluate_plan(problem, p0).feasible
    a, b = p0.stops[0], p0.stops[1]
    # Arrive exactly as planned: no re-plan, forecast = the plan's remaining stops.
    e_ab, t_ab = problem.energy[a.node, b.node], problem.time[a.node, b.node]
    sa.observe(EdgeObservation(0, a.node, b.node, t_ab, e_ab, b.soc_ref, b.k_ref))
    assert sa.state(0) == VehicleState(0, b.node, b.soc_ref, b.k_ref)
    assert sa.plan_rest(0) == p0.nodes[1:]
    st = sa.plan_status(0, problem)
    assert [s.node for s in st.forecast] == list(p0.nodes[2:])
    assert st.forecast_feasible and len(st.past) == 2
    assert [s.soc for s in st.forecast] == pytest.approx([s.soc_ref for s in p0.stops[2:]])
    assert not sa.divergence(0, problem).replan
    # Arrive much emptier and later than planned: both reasons fire.
    c = p0.stops[2]
    sa.observe(EdgeObservation(0, b.node, c.node, 60.0, 30.0, c.soc_ref - 20.0, c.k_ref + 60.0))
    reasons = " ".join(sa.divergence(0, problem).reasons)
    assert "below SOC_ref" in reasons and "past k_ref" in reasons
    assert sa.plan_rest(0) == p0.nodes[2:]
    # off plan (at a node the plan does not expect next): no rest to keep
    off = next(v for v in range(n) if v not in p0.nodes[2:4])
    sa.observe(EdgeObservation(0, c.node, off, 5.0, 5.0, 10.0, c.k_ref + 70.0))
    assert sa.plan_rest(0) == ()
    assert sa.plan_rest(1) == plan.plans[1].nodes


def test_divergence_at_the_plans_last_stop_is_reported_but_asks_no_replan() -> None:
    sa = _sa1(n=3)
    plan = VehiclePlan(0, (Stop(0, 100.0, 0.0), Stop(1, 90.0, 10.0), Stop(0, 80.0, 20.0)), (1,))
    sa.start_day([VehicleState(0, 0, 100.0, 0.0)])
    sa.set_plan(plan)
    problem = ProblemData(
        kinds=("depot", "customer", "customer"),
        time=np.full((3, 3), 10.0) * (1 - np.eye(3)),
        energy=np.full((3, 3), 10.0) * (1 - np.eye(3)),
        fleet_size=1,
    )
    # at the customer, far below SOC_ref and late: the rest of the plan is worth re-planning
    sa.observe(EdgeObservation(0, 0, 1, 50.0, 40.0, 60.0, 50.0))
    mid = sa.divergence(0, problem)
    assert mid.reasons and not mid.at_end and mid.replan
    # home, emptier and later than planned: reported, but nothing is left to re-plan
    sa.observe(EdgeObservation(0, 1, 0, 50.0, 40.0, 20.0, 100.0))
    end = sa.divergence(0, problem)
    reasons = " ".join(end.reasons)
    assert "below SOC_ref" in reasons and "past k_ref" in reasons
    assert end.at_end and not end.replan


def test_model_change_triggers_replan_only_when_bounds_rise() -> None:
    problem, _ = random_instance(2, n_customers=6, bounds="tight", time_limit=80.0)
    n = problem.n_nodes
    prior_t, prior_e = 3.0 * problem.time, 3.0 * problem.energy
    sa = SituationalAwareness1(n, (np.zeros((n, n)), prior_t), (np.zeros((n, n)), prior_e))
    for i in range(n):
        for j in range(i + 1, n):
            for k in (1.0, 1.02):  # two samples on every edge: the bounds drop from the prior
                sa.add_sample(i, j, k * problem.time[i, j], k * problem.energy[i, j])
    planned = sa.model()
    plan = DecisionMaker1().plan(problem, model=planned)
    sa.start_day([VehicleState(i, 0, 100.0, 0.0) for i in range(2)], plan)
    p = next(p for p in plan.plans if len(p.stops) > 3)
    legs = list(zip(p.nodes[:-1], p.nodes[1:], strict=True))

    def reasons() -> str:
        return " ".join(sa.divergence(p.vehicle, problem).reasons)

    # A third sample inside the range narrows the bounds: the plan got safer, no re-plan.
    for i, j in legs:
        sa.add_sample(i, j, 1.01 * problem.time[i, j], 1.01 * problem.energy[i, j])
    assert all(sa.model().energy_hi[leg] < planned.energy_hi[leg] for leg in legs)
    assert "model change" not in reasons()
    # Much longer traversals raise them: the rest of the plan is at risk.
    for i, j in legs:
        sa.add_sample(i, j, 2.0 * problem.time[i, j], 2.0 * problem.energy[i, j])
    assert "model change: time bound of the rest rose" in reasons()
    assert "model change: energy bound of the rest rose" in reasons()


@pytest.mark.parametrize(
    ("rule", "socs", "clock_at_depot"),
    [("plan_soc", [50.0, 10.0], 10.0 + 10.0 / 3.0 + 20.0), ("plan_time", [60.0, 20.0], 40.0)],
)
def test_forecast_follows_the_problems_charging_rule(
    rule: str, socs: list[float], clock_at_depot: float
) -> None:
    kinds = ("depot", "customer", "charger")
    edges = {(i, j): (10.0, 40.0) for i in range(3) for j in range(i + 1, 3)}
    problem = ProblemData.from_edges(kinds, edges, charging=rule, time_limit=1000.0)
    zeros = np.zeros((3, 3))
    sa = SituationalAwareness1(3, (zeros, problem.time), (zeros, problem.energy))
    sa.start_day([VehicleState(0, 0, 100.0, 0.0)])
    # the plan charges 10 s at the charger (60 → 90) and comes home with 10
    stops = (Stop(0, 100.0, 0.0), Stop(2, 60.0, 10.0, 10.0), Stop(1, 50.0, 30.0),
             Stop(0, 10.0, 40.0))  # fmt: skip
    sa.set_plan(VehiclePlan(0, stops, served=(1,)))
    sa.observe(EdgeObservation(0, 0, 2, 10.0, 20.0, 80.0, 10.0))  # 20 SOC better than planned
    st = sa.plan_status(0, problem)
    assert [s.soc for s in st.forecast] == pytest.approx(socs)
    assert st.forecast[-1].time == pytest.approx(clock_at_depot)
