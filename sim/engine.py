"""The discrete-event engine: the whole hierarchy, day after day, on one SimPy environment.

Day r: DM1 plans the fleet from SA1's model m̂1 (eq. (pe) upper bounds), every vehicle runs
as a SimPy process (:mod:`sim.vehicle`), Level 1 reacts at node arrivals (SA1 learns the
edge sample, tests divergence, DM1 re-plans when the mode asks). SA0 learns α̂ at the end of
every traversal and SA1 its sample at the arrival, so at the end of the day both models hold
the day's data and the next day's plan uses them. Deterministic for a seed: the world, the
daily α and every solver are deterministic.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import simpy

from controllers.agent import Level0Agent
from controllers.frame import EdgeFrame
from controllers.signals import EdgeTrajectory
from planners.dm1 import DecisionMaker1
from planners.sa1 import SituationalAwareness1
from planners.signals import EdgeObservation, VehiclePlan, VehicleState
from sim.config import RunConfig
from sim.results import (
    DayResult,
    EdgeDayBounds,
    EdgeLearning,
    RunResult,
    Timing,
    VehicleDay,
    WorldInfo,
)
from sim.vehicle import DayContext, vehicle_process
from sim.world import generate_world, planning_problem  # planning_problem: re-exported

ProgressCallback = Callable[[DayResult], None]


@dataclass(frozen=True, slots=True)
class EdgeSample:
    """One ô1 that SA1 learned: the edge's time and energy on ``day`` by ``vehicle``."""

    day: int
    vehicle: int
    from_node: int
    to_node: int
    time: float
    energy: float


@dataclass(frozen=True, slots=True)
class DrivenTraversal:
    """One traversal as the vehicle handed it to Level 0 at its end (world frame): n+1
    states [z, y, θ, v, soc] (the last one the state at the end) and n inputs [a, δ]."""

    vehicle: int
    from_node: int
    to_node: int
    states: np.ndarray
    inputs: np.ndarray
    stranded: bool
    soc_ref: float | None = None  # SOC_ref of the stop it drove to (replays the plan cache)


class Engine:
    """One run: world, Level 1 (SA1, DM1, shared by the fleet), Level 0 per vehicle."""

    def __init__(self, config: RunConfig, progress: ProgressCallback | None = None) -> None:
        self.config = config
        self.progress = progress
        self.world = generate_world(config.world, config.seed)
        self.problem = planning_problem(self.world)
        t_lo, t_hi, e_lo, e_hi = self.world.prior_bounds()
        l1 = config.level1_settings()
        self.sa1 = SituationalAwareness1(self.world.n_nodes, (t_lo, t_hi), (e_lo, e_hi), l1)
        self.dm1 = DecisionMaker1(l1)
        self.agents = [
            Level0Agent(config.level0, config.world.alpha_max)
            for _ in range(config.world.n_vehicles)
        ]
        self.env = simpy.Environment()
        self.timers = {"level0": 0.0, "plant": 0.0, "level1": 0.0}
        self.edges: dict[str, EdgeLearning] = {}
        self._day = 0
        self._planning_s = 0.0

    def restore(self, samples: Iterable[EdgeSample], driven: Iterable[DrivenTraversal]) -> int:
        """Give a fresh engine the learning of days driven before (a resumed or continued
        run); returns the number of SA1 samples.

        SA1 gets every ô1 in the order given (so m̂1 is the one at the end of those days);
        each vehicle's Level 0 learns each traversal as at the end of the edge
        (``Level0Agent.finish_traversal``: SA0's α̂ and DM0's safe sets), after its departure
        replayed to DM0's plan cache (with the α̂ SA0 then had, so the cache's lookups and
        solves are those of the day itself; a traversal without its SOC_ref is not replayed).
        """
        n = 0
        for o in samples:
            self.sa1.add_sample(o.from_node, o.to_node, o.time, o.energy)
            i, j = self.sa1.edge_key(o.from_node, o.to_node)
            rec = self.edges.setdefault(f"{i}-{j}", EdgeLearning(i, j))
            rec.observations.append((o.day, o.vehicle, o.time, o.energy))
            n += 1
        pos = self.world.positions
        for d in driven:
            if d.vehicle >= len(self.agents):
                continue  # a continuation with a smaller fleet
            a, b = pos[d.from_node], pos[d.to_node]
            frame = EdgeFrame((float(a[0]), float(a[1])), (float(b[0]), float(b[1])))
            edge = (d.from_node, d.to_node)
            agent = self.agents[d.vehicle]
            if d.soc_ref is not None:
                goal = (float(b[0]), float(b[1]))
                soc_goal = min(max(d.soc_ref, 0.0), self.config.world.battery)
                v_max = float(self.world.v_limit[d.from_node, d.to_node])
                agent.dm0.replay_departure(edge, d.states[0], goal, soc_goal, v_max,
                                           agent.sa0.alpha_hat(edge), frame.origin)  # fmt: skip
            driven_edge = EdgeTrajectory(d.states, d.inputs)
            agent.finish_traversal(driven_edge, d.stranded, edge, frame)
        return n

    # -- Level 1 event at a node arrival ------------------------------------------------------
    def on_arrival(
        self, vehicle: int, obs: EdgeObservation, remaining: list[int]
    ) -> tuple[VehiclePlan | None, str]:
        """SA1 update, divergence test, and (mode on_divergence) DM1 re-plan of the vehicle.

        A divergence at the plan's last stop is recorded but re-plans nothing (SA1's
        ``Divergence.replan`` is False there: no leg is left).
        """
        t0 = time.perf_counter()
        self.sa1.observe(obs)
        self._record_observation(vehicle, obs)
        div = self.sa1.divergence(vehicle, self.problem)
        reasons = "; ".join(div.reasons)
        plan = None
        if div.replan and self.config.replan == "on_divergence":
            state = VehicleState(vehicle, obs.to_node, obs.arrival_soc, obs.arrival_time)
            t1 = time.perf_counter()
            plan = self.dm1.replan(
                self.problem, state, remaining, self.sa1.model(), self.sa1.plan_rest(vehicle)
            )
            self._planning_s += time.perf_counter() - t1
            self.sa1.set_plan(plan)
        self.timers["level1"] += time.perf_counter() - t0
        return plan, reasons

    def on_strand(self, vehicle: int, obs: EdgeObservation) -> None:
        """SA1 learns the whole-edge estimate of a traversal that emptied the battery."""
        t0 = time.perf_counter()
        self.sa1.add_sample(obs.from_node, obs.to_node, obs.time, obs.energy)
        self._record_observation(vehicle, obs)
        self.timers["level1"] += time.perf_counter() - t0

    def _record_observation(self, vehicle: int, obs: EdgeObservation) -> None:
        """Keep the sample SA1 learned in the run's per-edge history (results, service).

        Keyed like SA1's samples: the directed pair with ``level1.directed``, else (min, max).
        """
        i, j = self.sa1.edge_key(obs.from_node, obs.to_node)
        rec = self.edges.setdefault(f"{i}-{j}", EdgeLearning(i, j))
        rec.observations.append((self._day, vehicle, obs.time, obs.energy))

    # -- one day ------------------------------------------------------------------------------
    def run_day(self, day: int) -> DayResult:
        self._day = day
        self._planning_s = 0.0
        cfg = self.config.world
        t0 = time.perf_counter()
        fleet = self.dm1.plan(self.problem, self.sa1.model())
        starts = [VehicleState(i, 0, cfg.battery, 0.0) for i in range(cfg.n_vehicles)]
        self.sa1.start_day(starts, fleet)
        dt_plan = time.perf_counter() - t0
        self.timers["level1"] += dt_plan
        self._planning_s += dt_plan
        ctx = DayContext(
            world=self.world,
            day=day,
            alpha=self.world.alpha_for_day(day),
            on_arrival=self.on_arrival,
            record_traces=self.config.record_traces,
            timers=self.timers,
            on_strand=self.on_strand,
        )
        out: list[VehicleDay] = []
        procs = [
            self.env.process(vehicle_process(self.env, i, self.agents[i], p, ctx, out))
            for i, p in enumerate(fleet.plans)
        ]
        self.env.run(until=self.env.all_of(procs))
        out.sort(key=lambda v: v.vehicle)
        # the next day starts when the last vehicle is done (days are iterations)
        self._record_bounds(day)
        return DayResult(
            day=day,
            vehicles=out,
            unserved=list(fleet.unserved),
            unservable=list(fleet.unservable),
            planning_s=self._planning_s,
        )

    def _record_bounds(self, day: int) -> None:
        m = self.sa1.model()
        for rec in self.edges.values():
            rec.bounds.append(EdgeDayBounds.of_edge(day, m, rec.i, rec.j))

    # -- the run ------------------------------------------------------------------------------
    def run(self) -> RunResult:
        wall0 = time.perf_counter()
        days = []
        for day in range(1, self.config.days + 1):
            res = self.run_day(day)
            days.append(res)
            if self.progress is not None:
                self.progress(res)
        wall = time.perf_counter() - wall0
        steps = sum(
            round(tr.executed_time / self.config.level0.dt)
            for d in days
            for v in d.vehicles
            for tr in v.traversals
        )
        sim_s = sum(v.end_time for d in days for v in d.vehicles)
        timing = Timing(
            wall_s=wall,
            level0_s=self.timers["level0"],
            level1_s=self.timers["level1"],
            plant_s=self.timers["plant"],
            control_steps=int(steps),
            simulated_vehicle_s=float(sim_s),
        )
        world = WorldInfo(
            positions=np.asarray(self.world.positions),
            kinds=[k.value for k in self.world.kinds],
            seed=self.config.seed,
        )
        return RunResult(
            config=self.config.model_dump(mode="json"),
            world=world,
            days=days,
            edges=self.edges,
            timing=timing,
        )


def run(config: RunConfig, progress: ProgressCallback | None = None) -> RunResult:
    """Run the whole experiment of ``config``; ``progress`` is called after every day."""
    return Engine(config, progress).run()
