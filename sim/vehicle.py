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
from dataclasses import dataclass

import numpy as np
import simpy

from controllers.agent import Level0Agent
from controllers.dynamics import SOC, Constraints
from controllers.signals import EdgeTrajectory
from planners.charging import charge_at
from planners.signals import EdgeObservation, VehiclePlan
from sim.plant import Plant
from sim.results import PlanRecord, Trace, Traversal, VehicleDay, Visit
from sim.world import NodeKind, World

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
    return PlanRecord(
        time=t,
        cause=cause,
        nodes=[s.node for s in plan.stops],
        soc_ref=[s.soc_ref for s in plan.stops],
        k_ref=[s.k_ref for s in plan.stops],
        charge_time=[s.charge_time for s in plan.stops],
        served=list(plan.served),
        feasible=plan.feasible,
    )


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


def vehicle_process(
    env: simpy.Environment,
    vehicle: int,
    agent: Level0Agent,
    plan: VehiclePlan,
    ctx: DayContext,
    out: list[VehicleDay],
) -> Generator[simpy.Event, None, None]:
    """Drive ``plan`` for one day; append the :class:`VehicleDay` record to ``out``."""
    world, cfg, s = ctx.world, ctx.world.config, agent.settings
    dt = s.dt
    pos = world.positions
    depot = 0
    limit = cfg.time_limit
    x = np.array([pos[depot, 0], pos[depot, 1], 0.0, 0.0, cfg.battery])
    buf = _TraceBuffer()
    plans = [plan_record(plan, 0.0, "day start")]
    visits = [Visit(depot, plan.stops[0].soc_ref, plan.stops[0].k_ref, x[SOC], 0.0)]
    traversals: list[Traversal] = []
    divergences: list[str] = []
    served: list[int] = []
    stranded = late = False
    min_soc = float(x[SOC])
    k = 0  # index of the current stop in the plan in force

    # The day clock: time since the last wait plus whole control steps. Not env.now minus the
    # day's start: env.now runs on through every day of the run, and its rounding grows with
    # it (1e-8 s by day 1000, enough to mark late a vehicle back exactly at the limit).
    clock_base, clock_steps = 0.0, 0

    def now() -> float:
        return clock_base + clock_steps * dt

    def record(u=(0.0, 0.0), edge=(-1, -1), pi0=(math.nan, math.nan)) -> None:
        if ctx.record_traces:
            buf.add(now(), x, u, edge, pi0)

    record()
    while k + 1 < len(plan.stops):
        a_node, stop = plan.stops[k].node, plan.stops[k]
        # -- charging: one timed wait (no stepping), cut at the time limit ----------------
        if stop.charge_time > 0:
            duration, _ = charge_at(stop, float(x[SOC]), cfg.charge_rate, cfg.battery,
                                    cfg.charging)  # fmt: skip
            wait = min(duration, max(limit - now(), 0.0))
            if wait > 0:
                yield env.timeout(wait)
                clock_base, clock_steps = now() + wait, 0
            x[SOC] = min(cfg.battery, x[SOC] + cfg.charge_rate * wait)
            visits[-1].charge_time = wait
            record()
            if wait < duration:
                late = True
                break
        # -- drive the edge with Level 0 on the true plant --------------------------------
        b_node, nxt = plan.stops[k + 1].node, plan.stops[k + 1]
        edge = (a_node, b_node)
        v_max = float(world.v_limit[a_node, b_node])
        alpha_true = float(ctx.alpha[a_node, b_node])
        plant = Plant(alpha_true, Constraints(v_max, s.a_max, s.delta_max), dt)
        budget = nxt.k_ref - now()
        t0 = time.perf_counter()
        alpha_hat = agent.sa0.alpha_hat(edge)
        goal = (float(pos[b_node, 0]), float(pos[b_node, 1]))
        origin = (float(pos[a_node, 0]), float(pos[a_node, 1]))
        soc_goal = min(max(nxt.soc_ref, 0.0), cfg.battery)
        bp = agent.begin_edge(edge, x.copy(), goal, soc_goal, v_max, max(budget, dt), origin)
        ctx.timers["level0"] += time.perf_counter() - t0
        depart, soc0, i0 = now(), float(x[SOC]), len(buf)
        leg_start = depart  # when Level 0's step count k started (departure or last restart)
        xs, us = [x.copy()], []
        arrived = False
        rest, restarts, fallbacks_before = 0, 0, 0
        while True:
            t0 = time.perf_counter()
            if agent.is_arrived(x):
                ctx.timers["level0"] += time.perf_counter() - t0
                arrived = True
                break
            u, pi0 = agent.step(x)
            t1 = time.perf_counter()
            x = plant.step(x, u)
            t2 = time.perf_counter()
            ctx.timers["level0"] += t1 - t0
            ctx.timers["plant"] += t2 - t1
            if ctx.record_traces:
                buf.add(now(), xs[-1], (float(u[0]), float(u[1])), edge,
                        (leg_start + pi0.arrival_step * dt, pi0.soc_arrival))  # fmt: skip
            xs.append(x.copy())
            us.append(u)
            yield env.timeout(dt)
            clock_steps += 1
            min_soc = min(min_soc, float(x[SOC]))
            rest = rest + 1 if x[3] <= s.stop_speed else 0
            if rest >= STALL_STEPS and restarts < MAX_RESTARTS and not agent.is_arrived(x):
                # Level 0 came to rest off the node (e.g. its plan ended just outside the
                # tolerance): re-plan the edge from here (a Level 0 re-plan, counted)
                t0 = time.perf_counter()
                fallbacks_before += agent.dm0.counters.total
                agent.begin_edge(edge, x.copy(), goal, soc_goal, v_max, max(nxt.k_ref - now(), dt),
                                 origin)  # fmt: skip
                ctx.timers["level0"] += time.perf_counter() - t0
                rest, restarts = 0, restarts + 1
                leg_start = now()  # begin_edge counts π0's arrival_step from here
            if x[SOC] <= 0.0:
                stranded = True
                break
            if now() > limit + 1e-9:
                late = True
                break
        states, inputs = np.array(xs), np.array(us, dtype=float).reshape(-1, 2)
        fallbacks = agent.dm0.counters.total + fallbacks_before
        t0 = time.perf_counter()
        agent.finish_traversal(EdgeTrajectory(states, inputs), stranded)
        ctx.timers["level0"] += time.perf_counter() - t0
        traversals.append(
            Traversal(
                day=ctx.day,
                vehicle=vehicle,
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
                fallbacks=fallbacks,
                restarts=restarts,
                trace_start=i0,
                trace_end=len(buf),
                plan_t=np.arange(bp.steps + 1) * dt,
                plan_soc=bp.states[:, SOC].copy(),
                arrival_speed=float(x[3]) if arrived else None,
            )
        )
        if stranded and ctx.on_strand is not None:
            est = whole_edge_estimate(vehicle, edge, np.asarray(origin), np.asarray(goal), x,
                                      len(us) * dt, soc0 - float(x[SOC]), now())  # fmt: skip
            ctx.on_strand(vehicle, est)
        if not arrived:
            record()
            break
        # -- node arrival: Level 1 event -------------------------------------------------
        x[3] = 0.0  # at rest (v ≤ stop_speed): the vehicle stops at the node
        record()
        if world.kinds[b_node] is NodeKind.CUSTOMER and b_node not in served:
            served.append(b_node)
        visits.append(Visit(b_node, nxt.soc_ref, nxt.k_ref, float(x[SOC]), now()))
        obs = EdgeObservation(
            vehicle, a_node, b_node, len(us) * dt, soc0 - float(x[SOC]), float(x[SOC]), now()
        )
        remaining = [c for c in plan.served if c not in served]
        new_plan, reasons = ctx.on_arrival(vehicle, obs, remaining)
        if reasons:
            divergences.append(f"t={now():.1f}s at {b_node}: {reasons}")
        if new_plan is not None:
            plan, k = new_plan, 0
            plans.append(plan_record(plan, now(), reasons))
        else:
            k += 1
    returned = (not stranded and not late) and plan.stops[k].node == depot and k > 0
    if not returned and not stranded and not late and k + 1 >= len(plan.stops):
        returned = plan.stops[-1].node == depot
    out.append(
        VehicleDay(
            vehicle=vehicle,
            plans=plans,
            visits=visits,
            traversals=traversals,
            customers_planned=len(plans[0].served),
            customers_served=len(served),
            min_soc_planned=plans[0].min_soc,
            min_soc_actual=min_soc,
            stranded=stranded,
            late=late,
            returned=returned,
            end_time=now(),
            divergences=divergences,
            trace=buf.to_trace() if ctx.record_traces else None,
        )
    )
