"""The vehicle process of the engine: one SimPy generator per vehicle and day.

Level 0 runs at a fixed rate: one ``env.timeout(dt)`` per control step while driving. At every
node arrival the process hands ô1 to Level 1 (SA1 update, divergence test, re-plan when the
mode asks). Charging is one timed wait, as long as the charging rule of the world says
(planners.charging). The plant uses the TRUE α of the day and V_max of the
edge; the controllers only see their estimates. Failures stop the vehicle for the rest of the
day and are recorded: SOC reaching 0 strands it, the daily time limit passing makes it late.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field

import numpy as np
import simpy

from controllers.agent import Level0Agent
from controllers.dynamics import SOC, Constraints
from controllers.signals import EdgeTrajectory
from planners.charging import charge_at
from planners.problem import NodeKind
from planners.signals import EdgeObservation, Stop, VehiclePlan
from sim.drive import drive_steps
from sim.plant import Plant
from sim.results import PlanRecord, Trace, Traversal, VehicleDay, Visit
from sim.world import World

STALL_STEPS = 30  # at rest off the node this long (3 s > a turn on the spot) = stalled
MAX_RESTARTS = 3

# Level 1 callback at a node arrival: (vehicle, observation) -> (new plan or None, reasons).
ArrivalHandler = Callable[[int, EdgeObservation, list[int]], tuple[VehiclePlan | None, str]]
# Level 1 callback when a vehicle strands mid-edge: (vehicle, whole-edge estimate).
StrandHandler = Callable[[int, EdgeObservation], None]
MIN_PROGRESS = 0.25  # extrapolate a stranded traversal from at least a quarter of the edge


def whole_edge_estimate(
    vehicle: int, edge: tuple[int, int], origin: np.ndarray, goal: np.ndarray, x: np.ndarray,
    time_so_far: float, energy_so_far: float, now: float,
) -> EdgeObservation:  # fmt: skip
    """ô1 of a traversal cut short by an empty battery, extrapolated to the whole edge.

    SA1 learns whole-edge totals; a stranded traversal measured only a part, so its time and
    energy are scaled by the share of the edge covered (along-track, at least MIN_PROGRESS).
    The start of an edge (turning, accelerating) costs more per metre than the rest, so the
    estimate errs high, the safe side for an upper bound. Without it the edge that emptied
    the battery would keep its optimistic bound and the same plan would fail again.
    """
    line = goal - origin
    progress = float(np.dot(x[:2] - origin, line) / max(float(np.dot(line, line)), 1e-12))
    share = min(max(progress, MIN_PROGRESS), 1.0)
    return EdgeObservation(
        vehicle, edge[0], edge[1], time_so_far / share, energy_so_far / share, float(x[SOC]), now
    )


def plan_record(plan: VehiclePlan, t: float, cause: str) -> PlanRecord:
    return PlanRecord(t, cause, plan.stops, list(plan.served), plan.feasible)


@dataclass
class DayContext:
    """What a vehicle process needs for one day (shared, read-only except the timers)."""

    world: World
    day: int
    alpha: np.ndarray  # TRUE α_ij of the day (plant only)
    on_arrival: ArrivalHandler
    record_traces: bool
    timers: dict[str, float]  # accumulated wall time: level0, plant
    on_strand: StrandHandler | None = None


class _TraceBuffer:
    """Per-step rows appended as Python lists (cheap), turned into arrays once at the end."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def add(self, t: float, x: np.ndarray, u: tuple[float, float], edge: tuple[int, int],
            pi0: tuple[float, float]) -> None:  # fmt: skip
        self.rows.append((t, *x.tolist(), u[0], u[1], edge[0], edge[1], pi0[0], pi0[1]))

    def __len__(self) -> int:
        return len(self.rows)

    def to_trace(self) -> Trace:
        a = np.array(self.rows, dtype=float).reshape(-1, 12)
        return Trace(
            t=a[:, 0].round(6),
            z=a[:, 1],
            y=a[:, 2],
            theta=a[:, 3],
            v=a[:, 4],
            soc=a[:, 5],
            a=a[:, 6],
            delta=a[:, 7],
            edge_from=a[:, 8].astype(int),
            edge_to=a[:, 9].astype(int),
            pi0_arrival_time=a[:, 10],
            pi0_arrival_soc=a[:, 11],
        )


@dataclass
class _Day:
    """One vehicle's day in progress: its state, day clock, trace and what it recorded."""

    env: simpy.Environment
    vehicle: int
    agent: Level0Agent
    ctx: DayContext
    x: np.ndarray
    plans: list[PlanRecord]
    visits: list[Visit]
    buf: _TraceBuffer = field(default_factory=_TraceBuffer)
    traversals: list[Traversal] = field(default_factory=list)
    divergences: list[str] = field(default_factory=list)
    served: list[int] = field(default_factory=list)
    stranded: bool = False
    late: bool = False
    min_soc: float = math.inf
    # The day clock: time since the last wait plus whole control steps. Not env.now minus the
    # day's start: env.now runs on through every day of the run, and its rounding grows with
    # it (1e-8 s by day 1000, enough to mark late a vehicle back exactly at the limit).
    clock_base: float = 0.0
    clock_steps: int = 0

    def now(self) -> float:
        return self.clock_base + self.clock_steps * self.agent.settings.dt

    def record(
        self,
        u: tuple[float, float] = (0.0, 0.0),
        edge: tuple[int, int] = (-1, -1),
        pi0: tuple[float, float] = (math.nan, math.nan),
    ) -> None:
        if self.ctx.record_traces:
            self.buf.add(self.now(), self.x, u, edge, pi0)


def _charge(day: _Day, stop: Stop) -> Generator[simpy.Event, None, None]:
    """Charging at ``stop``: one timed wait (no stepping), cut at the time limit (late)."""
    cfg, x = day.ctx.world.config, day.x
    duration, _ = charge_at(stop, float(x[SOC]), cfg.charge_rate, cfg.battery, cfg.charging)
    wait = min(duration, max(cfg.time_limit - day.now(), 0.0))
    if wait > 0:
        yield day.env.timeout(wait)
        day.clock_base, day.clock_steps = day.now() + wait, 0
    x[SOC] = min(cfg.battery, x[SOC] + cfg.charge_rate * wait)
    day.visits[-1].charge_time = wait
    day.record()
    day.late = wait < duration


def _drive(day: _Day, a_node: int, nxt: Stop) -> Generator[simpy.Event, None, Traversal]:
    """The edge a_node → nxt.node with Level 0 on the true plant, one ``env.timeout(dt)`` per
    control step, until arrival, an empty battery (stranded) or the time limit (late); a
    stall at rest off the node re-plans the edge (Level 0 restart, counted). Level 0 learns
    from the traversal at its end; returns its record."""
    ctx, agent, s = day.ctx, day.agent, day.agent.settings
    world, cfg, dt, buf = ctx.world, ctx.world.config, s.dt, day.buf
    pos = world.positions
    b_node = nxt.node
    edge = (a_node, b_node)
    v_max = float(world.v_limit[a_node, b_node])
    alpha_true = float(ctx.alpha[a_node, b_node])
    plant = Plant(alpha_true, Constraints(v_max, s.a_max, s.delta_max), dt)
    budget = nxt.k_ref - day.now()
    t0 = time.perf_counter()
    alpha_hat = agent.sa0.alpha_hat(edge)
    goal = (float(pos[b_node, 0]), float(pos[b_node, 1]))
    origin = (float(pos[a_node, 0]), float(pos[a_node, 1]))
    soc_goal = min(max(nxt.soc_ref, 0.0), cfg.battery)
    bp = agent.begin_edge(edge, day.x.copy(), goal, soc_goal, v_max, max(budget, dt), origin)
    ctx.timers["level0"] += time.perf_counter() - t0
    x = day.x
    depart, soc0, i0 = day.now(), float(x[SOC]), len(buf)
    qp_before = agent.dm0.lmpc.qp_fallbacks
    leg_start = depart  # when Level 0's step count k started (departure or last restart)
    xs, us = [x.copy()], []
    arrived = False
    rest, restarts, fallbacks_before = 0, 0, 0
    for step in drive_steps(agent, plant, x):
        u, pi0 = step.u, step.pi0
        x = day.x = step.x
        ctx.timers["level0"] += step.level0_s
        ctx.timers["plant"] += step.plant_s
        if ctx.record_traces:
            buf.add(day.now(), xs[-1], (float(u[0]), float(u[1])), edge,
                    (leg_start + pi0.arrival_step * dt, pi0.soc_arrival))  # fmt: skip
        xs.append(x.copy())
        us.append(u)
        yield day.env.timeout(dt)
        day.clock_steps += 1
        day.min_soc = min(day.min_soc, float(x[SOC]))
        rest = rest + 1 if x[3] <= s.stop_speed else 0
        if rest >= STALL_STEPS and restarts < MAX_RESTARTS and not agent.is_arrived(x):
            # Level 0 came to rest off the node (e.g. its plan ended just outside the
            # tolerance): re-plan the edge from here (a Level 0 re-plan, counted)
            t0 = time.perf_counter()
            fallbacks_before += agent.dm0.counters.total
            agent.begin_edge(edge, x.copy(), goal, soc_goal, v_max,
                             max(nxt.k_ref - day.now(), dt), origin, departure=False)  # fmt: skip
            ctx.timers["level0"] += time.perf_counter() - t0
            rest, restarts = 0, restarts + 1
            leg_start = day.now()  # begin_edge counts π0's arrival_step from here
        if x[SOC] <= 0.0:
            day.stranded = True
            break
        if day.now() > cfg.time_limit + 1e-9:
            day.late = True
            break
    else:
        arrived = True  # the steps ended at the node
    states, inputs = np.array(xs), np.array(us, dtype=float).reshape(-1, 2)
    fallbacks = agent.dm0.counters.total + fallbacks_before
    t0 = time.perf_counter()
    agent.finish_traversal(EdgeTrajectory(states, inputs), day.stranded)
    ctx.timers["level0"] += time.perf_counter() - t0
    traversal = Traversal(
        day=ctx.day,
        vehicle=day.vehicle,
        from_node=a_node,
        to_node=b_node,
        depart_time=depart,
        alpha_true=alpha_true,
        alpha_hat=alpha_hat,
        soc_ref=float(nxt.soc_ref),
        planned_time=bp.planned_time,
        planned_energy=soc0 - bp.soc_arrival,
        executed_time=len(us) * dt,
        executed_energy=soc0 - float(x[SOC]),
        arrived=arrived,
        deadline_violated=bp.deadline_violated,
        soc_violated=bp.soc_violated,
        soc_relaxed=bp.soc_relaxed,
        batch_fallback=bp.solver_fallback,
        batch_cached=bp.cached,
        qp_fallbacks=agent.dm0.lmpc.qp_fallbacks - qp_before,
        fallbacks=fallbacks,
        restarts=restarts,
        trace_start=i0,
        trace_end=len(buf),
        plan_t=np.arange(bp.steps + 1) * dt,
        plan_soc=bp.states[:, SOC].copy(),
        arrival_speed=float(x[3]) if arrived else None,
    )
    day.traversals.append(traversal)
    if day.stranded and ctx.on_strand is not None:
        est = whole_edge_estimate(day.vehicle, edge, np.asarray(origin), np.asarray(goal), x,
                                  len(us) * dt, soc0 - float(x[SOC]), day.now())  # fmt: skip
        ctx.on_strand(day.vehicle, est)
    return traversal


def _arrive(day: _Day, tr: Traversal, nxt: Stop, plan: VehiclePlan) -> VehiclePlan | None:
    """At the node: the vehicle stops there, the visit is recorded and Level 1 gets ô1 (SA1,
    the divergence test, a re-plan when the mode asks). Returns the new plan, if any."""
    x, b_node = day.x, tr.to_node
    x[3] = 0.0  # at rest (v ≤ stop_speed): the vehicle stops at the node
    day.record()
    if day.ctx.world.kinds[b_node] is NodeKind.CUSTOMER and b_node not in day.served:
        day.served.append(b_node)
    now, soc = day.now(), float(x[SOC])
    day.visits.append(Visit(b_node, nxt.soc_ref, nxt.k_ref, soc, now))
    obs = EdgeObservation(day.vehicle, tr.from_node, b_node, tr.executed_time,
                          tr.executed_energy, soc, now)  # fmt: skip
    remaining = [c for c in plan.served if c not in day.served]
    new_plan, reasons = day.ctx.on_arrival(day.vehicle, obs, remaining)
    if reasons:
        day.divergences.append(f"t={now:.1f}s at {b_node}: {reasons}")
    if new_plan is not None:
        day.plans.append(plan_record(new_plan, now, reasons))
    return new_plan


def vehicle_process(
    env: simpy.Environment,
    vehicle: int,
    agent: Level0Agent,
    plan: VehiclePlan,
    ctx: DayContext,
    out: list[VehicleDay],
) -> Generator[simpy.Event, None, None]:
    """Drive ``plan`` for one day (charge, drive the edge, arrive, stop by stop); append the
    :class:`VehicleDay` record to ``out``."""
    cfg, pos, depot = ctx.world.config, ctx.world.positions, 0
    x = np.array([pos[depot, 0], pos[depot, 1], 0.0, 0.0, cfg.battery])
    day = _Day(
        env, vehicle, agent, ctx, x,
        plans=[plan_record(plan, 0.0, "day start")],
        visits=[Visit(depot, plan.stops[0].soc_ref, plan.stops[0].k_ref, x[SOC], 0.0)],
        min_soc=float(x[SOC]),
    )  # fmt: skip
    k = 0  # index of the current stop in the plan in force
    day.record()
    while k + 1 < len(plan.stops):
        stop = plan.stops[k]
        if stop.charge_time > 0:
            yield from _charge(day, stop)
            if day.late:
                break
        nxt = plan.stops[k + 1]
        tr = yield from _drive(day, stop.node, nxt)
        if not tr.arrived:
            day.record()
            break
        new_plan = _arrive(day, tr, nxt, plan)
        if new_plan is not None:
            plan, k = new_plan, 0
        else:
            k += 1
    fine = not day.stranded and not day.late
    returned = fine and plan.stops[k].node == depot and k > 0
    if not returned and fine and k + 1 >= len(plan.stops):
        returned = plan.stops[-1].node == depot
    out.append(
        VehicleDay(
            vehicle=vehicle,
            plans=day.plans,
            visits=day.visits,
            traversals=day.traversals,
            customers_planned=len(day.plans[0].served),
            customers_served=len(day.served),
            min_soc_planned=day.plans[0].min_soc,
            min_soc_actual=day.min_soc,
            stranded=day.stranded,
            late=day.late,
            returned=returned,
            end_time=day.now(),
            divergences=day.divergences,
            trace=day.buf.to_trace() if ctx.record_traces else None,
        )
    )
