"""The engine end to end on small worlds: real Level 0 (CasADi) and Level 1 (exact router)."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
import simpy

from controllers.agent import Level0Agent
from controllers.settings import Level0Settings
from planners.signals import EdgeObservation, Stop, VehiclePlan, VehicleState
from sim.config import RunConfig
from sim.engine import Engine, run
from sim.results import VehicleDay, to_dict
from sim.vehicle import DayContext, vehicle_process
from sim.world import WorldConfig, generate_world
from tests.worlds import TINY_WORLD


@pytest.fixture(scope="module")
def small_run():
    cfg = RunConfig(days=4, seed=1, world=TINY_WORLD, focus_edge=(0, 1))
    return cfg, run(cfg)


_HASH_SCRIPT = """
import hashlib, json
from sim.config import RunConfig
from sim.engine import run
from sim.results import to_dict
cfg = RunConfig(days=1, seed=1, world=%r, focus_edge=(0, 1))
d = to_dict(run(cfg))
d.pop("timing")
for day in d["days"]:
    day.pop("planning_s")
print("HASH", hashlib.sha256(json.dumps(d).encode()).hexdigest())
"""


def test_run_is_bit_identical_for_a_seed_in_fresh_processes() -> None:
    hashes = []
    for _ in range(2):
        p = subprocess.run(
            [sys.executable, "-c", _HASH_SCRIPT % TINY_WORLD],
            capture_output=True,
            text=True,
            check=True,
        )
        hashes.append(next(ln for ln in p.stdout.splitlines() if ln.startswith("HASH")))
    assert hashes[0] == hashes[1]


def test_rerun_in_one_process_gives_the_same_outcomes(small_run) -> None:
    # Level 0 solvers are shared per process (qpOASES warm state): round-off may differ, the
    # discrete outcomes (plans, visits, served, failures) may not
    cfg, first = small_run
    again = run(cfg.with_overrides(days=2))
    for d1, d2 in zip(first.days[:2], again.days, strict=True):
        for v1, v2 in zip(d1.vehicles, d2.vehicles, strict=True):
            assert [p.nodes for p in v1.plans] == [p.nodes for p in v2.plans]
            assert [x.node for x in v1.visits] == [x.node for x in v2.visits]
            assert (v1.customers_served, v1.failed) == (v2.customers_served, v2.failed)
            np.testing.assert_allclose(
                [x.soc for x in v1.visits], [x.soc for x in v2.visits], atol=1e-6
            )


def test_results_are_json_serialisable_and_complete(small_run) -> None:
    _, res = small_run
    d = json.loads(json.dumps(to_dict(res)))
    assert len(d["days"]) == 4
    v = d["days"][0]["vehicles"][0]
    for key in ("plans", "visits", "traversals", "min_soc_planned", "min_soc_actual", "trace"):
        assert key in v
    assert set(v["trace"]) >= {"t", "z", "y", "theta", "v", "soc", "a", "delta", "edge_from"}
    assert d["edges"], "edge observations and bounds by day are recorded"
    edge = next(iter(d["edges"].values()))
    assert edge["observations"] and len(edge["bounds"]) >= 1


def test_every_day_starts_full_at_the_depot_and_plans_are_served(small_run) -> None:
    cfg, res = small_run
    depot = res.world.positions[0]
    for day in res.days:
        for v in day.vehicles:
            tr = v.trace
            assert tr.soc[0] == cfg.world.battery
            assert np.hypot(tr.z[0] - depot[0], tr.y[0] - depot[1]) == 0.0
            if not v.failed:
                assert v.customers_served == v.customers_planned
                assert v.visits[-1].node == 0


def test_learning_lowers_the_planned_energy_of_driven_edges(small_run) -> None:
    cfg, res = small_run
    # eq. (pe): b̂ ≤ the prior b_max, below it on an edge whose samples are tight enough
    _, _, _, prior = generate_world(cfg.world, cfg.seed).prior_bounds()
    learned = [rec for rec in res.edges.values() if rec.bounds[-1].count >= 2]
    assert learned, "the small world drives some edges twice or more"
    for rec in learned:
        assert all(b.energy_hi <= prior[rec.i, rec.j] + 1e-9 for b in rec.bounds)
    lowered = [rec for rec in learned if rec.bounds[-1].energy_hi < prior[rec.i, rec.j] - 1e-6]
    assert lowered, "no driven edge's planned energy fell below its prior"


def test_level0_time_does_not_rise_along_a_repeated_edge(small_run) -> None:
    """Same directed edge, same predecessor, feasible batch plans: time never rises > 1 step."""
    cfg, res = small_run
    dt = cfg.level0.dt
    seen: dict[tuple[int, int, int], list[float]] = {}
    for day in res.days:
        for v in day.vehicles:
            prev = {}
            for k, tr in enumerate(v.traversals):
                pred = v.traversals[k - 1].from_node if k > 0 else -1
                prev[(tr.from_node, tr.to_node)] = pred
                if tr.arrived and not tr.soc_violated:
                    seen.setdefault((pred, tr.from_node, tr.to_node), []).append(tr.executed_time)
    repeated = {k: ts for k, ts in seen.items() if len(ts) >= 3}
    assert repeated, "the small world drives some edges on several days"
    for ts in repeated.values():
        assert all(b <= a + dt + 1e-9 for a, b in itertools.pairwise(ts)), ts


def test_arrival_soc_meets_soc_ref_when_the_plan_holds_under_the_true_alpha(small_run) -> None:
    cfg, res = small_run
    world = generate_world(cfg.world, cfg.seed)
    checked = 0
    for day in res.days:
        alpha = world.alpha_for_day(day.day)
        for v in day.vehicles:
            plan = v.plans[0]
            ok = True  # on every edge so far α_true × Level 0's planned path fits the bound
            for k in range(1, len(v.visits)):
                a, b = plan.nodes[k - 1], plan.nodes[k]
                tr = v.traversals[k - 1]
                start = plan.soc_ref[k - 1] + 3.0 * plan.charge_time[k - 1]
                ok &= alpha[a, b] * tr.planned_energy / tr.alpha_hat <= start - plan.soc_ref[k]
                if ok and start <= 100:
                    assert v.visits[k].soc >= v.visits[k].planned_soc - 1e-6
                    checked += 1
    assert checked > 0


def _one_vehicle(
    world_cfg: WorldConfig,
    stops: list[Stop],
    days_alpha: float | None = None,
    strands: list | None = None,
    settings: Level0Settings | None = None,
    start: float = 0.0,
):
    world = generate_world(world_cfg, 0)
    env = simpy.Environment(initial_time=start)  # start: env.now when the day begins
    agent = Level0Agent(settings or Level0Settings())
    alpha = np.full((world.n_nodes, world.n_nodes), days_alpha or 0.3)
    events = []

    def on_arrival(vehicle, obs, remaining):
        events.append(obs)
        return None, ""

    def on_strand(vehicle, obs):
        if strands is not None:
            strands.append(obs)

    ctx = DayContext(world, 1, alpha, on_arrival, True, {"level0": 0.0, "plant": 0.0},
                     on_strand=on_strand)  # fmt: skip
    plan = VehiclePlan(0, tuple(stops), served=tuple(s.node for s in stops if s.node not in (0,)))
    out: list[VehicleDay] = []
    env.process(vehicle_process(env, 0, agent, plan, ctx, out))
    env.run()
    return world, agent, out[0], events


def test_running_out_of_charge_strands_the_vehicle_and_still_feeds_sa0() -> None:
    # 2 customers on a 400 m grid without chargers: α = 0.5 drains 100 SOC in 200 m
    cfg = WorldConfig(n_customers=2, n_chargers=0, grid_size=400.0, time_limit=1000.0)
    world = generate_world(cfg, 0)
    far = int(np.argmax(world.distances[0, 1:3])) + 1
    assert world.distances[0, far] * 2 * 0.5 > 100
    stops = [Stop(0, 100.0, 0.0), Stop(far, 50.0, 100.0), Stop(0, 0.0, 200.0)]
    strands: list = []
    _, agent, vd, _ = _one_vehicle(cfg, stops, days_alpha=0.5, strands=strands)
    assert vd.stranded and not vd.returned and vd.failed
    # Level 1 gets the stranded traversal as a whole-edge estimate: more than what was spent,
    # about α × the edge's length, on the high side
    (est,) = strands
    last = vd.traversals[-1]
    edge_energy = 0.5 * world.distances[last.from_node, last.to_node]
    assert est.energy > last.executed_energy
    assert edge_energy <= est.energy <= 1.15 * edge_energy
    assert est.time > last.executed_time
    assert vd.min_soc_actual == 0.0 and vd.trace.soc[-1] == 0.0
    assert vd.traversals[-1].arrived is False
    # the strand stops the vehicle: no control step after SOC hit 0
    assert np.count_nonzero(vd.trace.soc == 0.0) <= 2
    # the partial traversal still taught SA0 the edge's α (least squares on its v, soc)
    last = vd.traversals[-1]
    assert agent.sa0.measured((last.from_node, last.to_node))
    assert agent.sa0.measured((last.from_node, last.to_node))[-1] == pytest.approx(0.5, rel=1e-3)


def test_time_limit_marks_the_vehicle_late_and_stops_it() -> None:
    cfg = WorldConfig(n_customers=2, n_chargers=0, grid_size=100.0, time_limit=5.0)
    world = generate_world(cfg, 0)
    stops = [Stop(0, 100.0, 0.0), Stop(1, 90.0, 4.0), Stop(0, 80.0, 5.0)]
    _, _, vd, _ = _one_vehicle(cfg, stops)
    assert world.distances[0, 1] > 10  # cannot be done in 5 s
    assert vd.late and vd.failed and not vd.stranded
    assert vd.end_time == pytest.approx(5.0, abs=0.11)


def test_the_day_clock_does_not_drift_with_the_runs_time() -> None:
    """A day that starts after 1000 paper days (env.now = 160 000 s) keeps an exact clock:
    its times are whole control steps, as on day 1. Counted as env.now minus the day's start
    they were off by up to ~1e-8 s, more than the time limit's tolerance."""
    cfg = WorldConfig(n_customers=2, n_chargers=0, grid_size=100.0, time_limit=1000.0)
    stops = [Stop(0, 100.0, 0.0), Stop(1, 50.0, 100.0), Stop(0, 0.0, 200.0)]
    runs = [_one_vehicle(cfg, stops, start=t0)[2] for t0 in (0.0, 160_000.0)]
    dt = Level0Settings().dt
    for vd in runs:
        assert vd.returned and len(vd.trace.t) > 100
        assert np.abs(vd.trace.t - np.round(vd.trace.t / dt) * dt).max() < 1e-12
    assert np.array_equal(runs[0].trace.t, runs[1].trace.t)
    assert runs[0].end_time == runs[1].end_time


def _charge_gap(vd: VehicleDay) -> int:
    """Index of the trace row before the charge: the only gap longer than a step."""
    return int(np.flatnonzero(np.diff(vd.trace.t) > 0.15)[0])


def test_charging_for_the_planned_time_is_one_timed_wait_without_control_steps() -> None:
    cfg = WorldConfig(n_customers=1, n_chargers=1, grid_size=100.0, time_limit=1000.0,
                      charging="plan_time")  # fmt: skip
    stops = [Stop(0, 100.0, 0.0), Stop(2, 80.0, 30.0, charge_time=4.0), Stop(0, 60.0, 60.0)]
    _, _, vd, events = _one_vehicle(cfg, stops)
    tr = vd.trace
    i = _charge_gap(vd)
    assert tr.t[i + 1] - tr.t[i] == pytest.approx(4.0)
    assert tr.soc[i + 1] - tr.soc[i] == pytest.approx(min(4.0 * 3.0, 100.0 - tr.soc[i]))
    assert tr.edge_from[i + 1] == -1  # not driving while charging
    assert vd.visits[1].charge_time == pytest.approx(4.0)
    assert vd.returned and [e.to_node for e in events] == [2, 0]


@pytest.mark.parametrize("planned_arrival", [40.0, 99.0])
def test_charging_to_the_plan_soc_charges_the_deficit_only(planned_arrival: float) -> None:
    # the plan departs the charger with SOC_ref + 4 s × 3 /s; the vehicle charges up to that
    cfg = WorldConfig(n_customers=1, n_chargers=1, grid_size=100.0, time_limit=1000.0)
    stops = [Stop(0, 100.0, 0.0), Stop(2, planned_arrival, 30.0, charge_time=4.0),
             Stop(0, 0.0, 60.0)]  # fmt: skip
    _, _, vd, _ = _one_vehicle(cfg, stops)
    arrival = vd.visits[1].soc
    target = min(planned_arrival + 12.0, 100.0)
    assert vd.visits[1].charge_time == pytest.approx(max(target - arrival, 0.0) / 3.0)
    if target > arrival:  # one timed wait up to the plan's SOC, no control step inside
        tr = vd.trace
        i = _charge_gap(vd)
        assert tr.soc[i] == pytest.approx(arrival) and tr.soc[i + 1] == pytest.approx(target)
        assert tr.edge_from[i + 1] == -1
    else:  # arrived with more than the plan departs with: no charging at all
        assert not np.any(np.diff(vd.trace.t) > 0.15)
    assert vd.returned


def test_on_divergence_replans_from_the_actual_state_and_records_the_cause() -> None:
    # P_E = 0.01 makes the bounds ≈ the largest sample: arrivals below SOC_ref follow
    cfg = RunConfig(days=4, seed=1, p_e=0.01, world=TINY_WORLD, focus_edge=(0, 1),
                    replan="on_divergence", level1={"soc_threshold": 0.0})  # fmt: skip
    res = Engine(cfg).run()
    found = 0
    for d in res.days:
        for v in d.vehicles:
            for p in v.plans[1:]:
                found += 1
                assert "below SOC_ref" in p.cause or "forecast" in p.cause or "model" in p.cause
                visit = next(x for x in v.visits if x.time == p.time)
                assert p.nodes[0] == visit.node  # re-planned from where the vehicle is
                assert p.soc_ref[0] == pytest.approx(visit.soc)  # ... with its actual SOC
    assert found > 0


def test_config_errors_name_the_field() -> None:
    with pytest.raises(ValueError, match="p_e"):
        RunConfig(p_e=1.5)
    with pytest.raises(ValueError, match=r"level1\.p_e"):
        RunConfig(level1={"p_e": 0.5})
    with pytest.raises(ValueError, match=r"level1\.soc_threshold"):
        RunConfig(level1={"soc_threshold": -1})
    with pytest.raises(ValueError, match="focus_edge"):
        RunConfig(focus_edge=(0, 99))
    with pytest.raises(ValueError, match="replan"):
        RunConfig(replan="sometimes")


def test_a_stranded_traversal_teaches_sa1_its_whole_edge_estimate() -> None:
    engine = Engine(RunConfig(days=1, seed=1, p_e=0.5, world=TINY_WORLD, focus_edge=(0, 1)))
    for e in (10.0, 11.0):  # two low samples: eq. (pe) gives an optimistic bound
        engine.sa1.add_sample(0, 1, 5.0, e)
    before = engine.sa1.model().energy_hi[0, 1]
    engine.on_strand(0, EdgeObservation(0, 0, 1, 6.0, 20.0, 0.0, 50.0))
    assert engine.sa1.samples(0, 1)[-1] == (6.0, 20.0)
    assert engine.sa1.model().energy_hi[0, 1] > max(before, 20.0)
    assert engine.edges["0-1"].observations[-1][2:] == (6.0, 20.0)


def test_divergence_at_the_final_depot_arrival_is_recorded_without_a_replan() -> None:
    cfg = RunConfig(days=1, seed=1, world=TINY_WORLD, focus_edge=(0, 1), replan="on_divergence")
    engine = Engine(cfg)
    engine.sa1.start_day([VehicleState(0, 0, 100.0, 0.0)])
    engine.sa1.set_plan(
        VehiclePlan(0, (Stop(0, 100.0, 0.0), Stop(1, 90.0, 10.0), Stop(0, 80.0, 20.0)), (1,))
    )
    # the customer on plan, then home far emptier and later than planned
    plan, reasons = engine.on_arrival(0, EdgeObservation(0, 0, 1, 10.0, 10.0, 90.0, 10.0), [])
    assert plan is None and reasons == ""
    plan, reasons = engine.on_arrival(0, EdgeObservation(0, 1, 0, 60.0, 60.0, 30.0, 70.0), [])
    assert "below SOC_ref" in reasons and "past k_ref" in reasons  # reported ...
    assert plan is None  # ... but there is nothing left to re-plan


def test_a_node_within_the_arrival_tolerance_is_reached_without_a_step() -> None:
    # 30 customers on a 10 m grid: nodes 11 and 14 lie 0.15 m apart (< node_tolerance 0.2 m)
    cfg = WorldConfig(n_customers=30, n_chargers=0, grid_size=10.0, time_limit=1000.0)
    world = generate_world(cfg, 0)
    assert world.distances[11, 14] < Level0Settings().node_tolerance
    stops = [Stop(0, 100.0, 0.0), Stop(11, 90.0, 10.0), Stop(14, 80.0, 20.0), Stop(0, 70.0, 30.0)]
    _, _, vd, events = _one_vehicle(cfg, stops)
    close = vd.traversals[1]
    assert (close.from_node, close.to_node, close.executed_time) == (11, 14, 0.0)
    assert close.arrived and vd.returned and vd.customers_served == 2
    assert (events[1].time, events[1].energy) == (0.0, 0.0)  # SA1's sample of that edge


def test_pi0_arrival_time_after_a_level0_restart_counts_from_the_restart() -> None:
    # turning at 0.3 rad/s, the U-turn from the depot to node 1 keeps the vehicle at rest for
    # longer than the stall test (3 s): the engine restarts Level 0 (begin_edge) mid-turn
    cfg = WorldConfig(n_customers=2, n_chargers=0, grid_size=20.0, time_limit=1000.0)
    stops = [Stop(0, 100.0, 0.0), Stop(1, 50.0, 100.0), Stop(0, 0.0, 200.0)]
    _, _, vd, events = _one_vehicle(cfg, stops, settings=Level0Settings(delta_max=0.3))
    tr, trace = vd.traversals[0], vd.trace
    assert tr.restarts >= 1 and tr.arrived
    rows = slice(tr.trace_start, tr.trace_end)
    t, predicted = trace.t[rows], trace.pi0_arrival_time[rows]
    # π0 predicts an arrival ahead of now, and at the last step the arrival that happened
    assert np.all(predicted >= t - 1e-9)
    assert predicted[-1] == pytest.approx(events[0].arrival_time, abs=2 * Level0Settings().dt)


def test_directed_learning_records_each_direction_with_its_own_bounds() -> None:
    cfg = RunConfig(days=2, seed=1, world=TINY_WORLD, focus_edge=(0, 1), record_traces=False,
                    level1={"directed": True})  # fmt: skip
    res = run(cfg)
    driven = {(t.from_node, t.to_node) for d in res.days for v in d.vehicles for t in v.traversals}
    assert any(i > j for i, j in driven), "some edge is driven from its higher node"
    assert {(rec.i, rec.j) for rec in res.edges.values()} == driven
    for key, rec in res.edges.items():
        assert key == f"{rec.i}-{rec.j}"
        for b in rec.bounds:  # the bounds of day d are learned from that direction's samples
            assert b.count == sum(1 for o in rec.observations if o[0] <= b.day)


def test_sa0s_prior_is_the_worlds_highest_alpha_unless_set() -> None:
    """A world whose α reaches 0.8 must not start Level 0 from the paper's 0.5: the first
    traversal of every edge would plan with less energy than it may take."""
    world = {**TINY_WORLD, "alpha_min": 0.3, "alpha_max": 0.8}
    engine = Engine(RunConfig(days=1, seed=1, world=world))
    assert {a.sa0.alpha_hat((0, 1)) for a in engine.agents} == {0.8}
    engine = Engine(RunConfig(days=1, seed=1, world=world, level0={"alpha_prior": 0.9}))
    assert {a.sa0.alpha_hat((0, 1)) for a in engine.agents} == {0.9}
    assert Level0Agent().sa0.alpha_hat((0, 1)) == 0.5  # a lone vehicle: the paper's α_max
    # a preset changed to another world keeps following it
    cfg = RunConfig(days=1, seed=1, world=TINY_WORLD).with_overrides(world={"alpha_max": 0.7})
    assert {a.sa0.alpha_hat((0, 1)) for a in Engine(cfg).agents} == {0.7}
