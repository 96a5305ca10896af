"""DM0 of one vehicle: the batch plan once per edge, the LMPC every step, the fallbacks.

Step-wise interface for the engine:
``begin_edge(...)`` → BatchPlan (eqs. llocgen, batch; initialises SS^r),
``step(state)`` → (u0, π0) (eqs. lmpc, lowlevelpi0),
``end_edge(trajectory)`` → SS^{r+1} = SS^r ∪ executed trajectory.

A solver failure never raises: the step falls back to the shifted previous solution while it
lasts (N steps), then to the batch plan's input at the nearest batch state, and counts it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Hashable, Iterable
from typing import Any

import numpy as np

from controllers.batch import BatchOCP
from controllers.dynamics import NU, NX, SOC, V
from controllers.frame import EdgeFrame
from controllers.lmpc import LMPC
from controllers.plan_cache import BatchPlanCache, CachedPlan
from controllers.safe_set import SafeSet, StoredTrajectory
from controllers.settings import Level0Settings
from controllers.signals import BatchPlan, EdgeTrajectory, FallbackCounters, Plan0

_BATCH: dict[str, BatchOCP] = {}
_NN_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0])  # z [m], y [m], θ [rad], v [m/s]


def shared_batch(settings: Level0Settings) -> BatchOCP:
    """The batch OCP is built once per settings and shared by all vehicles: it keeps no state
    between solves (IPOPT starts each from the given initial guess).

    The LMPC is not shared: qpOASES hot-starts every QP from the previous call's active set,
    and the engine interleaves the vehicles step by step, so a shared solver started each
    vehicle's QP from the other vehicle's. That cost extra working-set iterations and QP
    failures (seed 6 of the ``small`` preset: 7 fallbacks instead of 2 over 8 days) and made
    a vehicle's trajectory depend on what the rest of the fleet was doing.
    """
    key = settings.model_dump_json()
    if key not in _BATCH:
        _BATCH[key] = BatchOCP(settings)
    return _BATCH[key]


def _nearest(traj: StoredTrajectory, x: np.ndarray) -> int:
    """Index of the stored state nearest to the edge-frame state x (weighted z, y, θ, v)."""
    return int(np.argmin(((traj.states[:, :4] - x[:4]) ** 2 * _NN_WEIGHTS).sum(axis=1)))


def _check_state(name: str, x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float).reshape(-1)
    if x.shape != (NX,) or not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: need 5 finite numbers [z, y, θ, v, soc], got {x}")
    return x


class DecisionMaker0:
    """DM0 of one vehicle; keeps one safe set per (directed) edge key."""

    def __init__(self, settings: Level0Settings | None = None) -> None:
        self.settings = settings or Level0Settings()
        self.lmpc = LMPC(self.settings)  # its own: the QP's hot-start memory is per vehicle
        self.batch = shared_batch(self.settings)
        self.safe_sets: dict[Hashable, SafeSet] = {}
        s = self.settings
        self.plan_cache = BatchPlanCache(
            s.dt, s.batch_cache_heading, s.batch_cache_offset, s.stop_speed
        )
        self.fail_steps: set[int] = set()
        self._active = False

    # -- begin ------------------------------------------------------------------------------
    def begin_edge(
        self,
        edge: Hashable,
        start: np.ndarray,
        goal: tuple[float, float],
        soc_ref: float,
        time_budget: float | None,
        v_max: float,
        alpha_hat: float,
        origin: tuple[float, float] | None = None,
        departure: bool = True,
    ) -> BatchPlan:
        """Solve the batch problem from ``start`` to ``goal`` and prepare SS^r of ``edge``.

        ``time_budget`` is k_ref − now in seconds (None: no deadline); ``origin`` is the
        departure node (default: the start position) and fixes the edge frame. A
        ``departure`` (not a re-plan of an edge begun, which passes False) may reuse a cached
        plan (settings ``batch_cache``; controllers/plan_cache.py).
        """
        s = self.settings
        start = _check_state("start", start)
        if not (math.isfinite(v_max) and v_max > 0):
            raise ValueError(f"v_max: must be a positive speed, got {v_max}")
        if not (math.isfinite(alpha_hat) and alpha_hat >= 0):
            raise ValueError(f"alpha_hat: must be >= 0, got {alpha_hat}")
        if not (math.isfinite(soc_ref) and 0 <= soc_ref <= 100):
            raise ValueError(f"soc_ref: must be in [0, 100], got {soc_ref}")
        if time_budget is not None and not time_budget > 0:
            raise ValueError(f"time_budget: must be positive or None, got {time_budget}")
        frame, x0 = self._departure_frame(start, goal, v_max, origin)
        r = self._batch_plan(edge, x0, frame.length, v_max, alpha_hat, soc_ref, time_budget,
                             cached=departure)  # fmt: skip
        batch_traj = StoredTrajectory(r["states"], r["inputs"])
        ss = self.safe_sets.setdefault(edge, SafeSet(s.ss_memory))
        if ss.trajectories and abs(ss.length - frame.length) > s.node_tolerance:
            raise ValueError(
                f"edge: key {edge!r} was driven with length {ss.length:.2f} m, now "
                f"{frame.length:.2f} m; one key per (directed) edge"
            )
        ss.length = frame.length
        # SOC_ref out of reach: aim for the batch plan's arrival SOC (the best m̂0 can do);
        # also when the plan meets SOC_ref only up to its dt-grid round-off
        soc_target = min(soc_ref, float(r["states"][-1, SOC]))
        ss.prepare(
            batch_traj, s.ss_trajectories, s.horizon + s.ss_points, soc_target, alpha_hat, s.dt
        )
        self._edge, self._frame, self._ss, self._batch_traj = edge, frame, ss, batch_traj
        self._alpha, self._soc_ref, self._v_max = alpha_hat, soc_ref, v_max
        self._bounds = self.lmpc.bounds(v_max)
        self.lmpc.reset()
        self._k = 0
        self._last: tuple[int, np.ndarray, np.ndarray, Plan0] | None = None
        self._executed: list[np.ndarray] = []
        self._inputs: list[np.ndarray] = []
        self.counters = FallbackCounters()
        self.solve_ms: list[float] = []
        self._active = True
        n = s.horizon
        u0 = np.zeros((n, NU))
        m = min(n, batch_traj.steps)
        u0[:m] = batch_traj.inputs[:m]
        self._w = np.concatenate(
            [u0.ravel(), np.full(self.lmpc.k, 1.0 / self.lmpc.k), self.lmpc.w_slack]
        )
        self._query = batch_traj.states[min(n, batch_traj.steps)]
        world = frame.to_world(r["states"])
        self.batch_plan = BatchPlan(
            states=world,
            inputs=r["inputs"],
            time_continuous=r["time_continuous"],
            steps=batch_traj.steps,
            dt=s.dt,
            soc_arrival=float(world[-1, SOC]),
            deadline_violated=r["deadline_violated"],
            soc_violated=r["soc_violated"],
            solver_failed=r["solver_failed"],
            solve_ms=r["solve_ms"],
            intervals=r["intervals"],
            soc_relaxed=r["soc_relaxed"],
            solver_fallback=r["solver_fallback"],
            cached=r["cached"],
        )
        if r["solver_failed"]:
            self.counters.failures += 1
        return self.batch_plan

    @staticmethod
    def _departure_frame(
        start: np.ndarray, goal: tuple[float, float], v_max: float,
        origin: tuple[float, float] | None,
    ) -> tuple[EdgeFrame, np.ndarray]:  # fmt: skip
        """The edge frame (from ``origin``, default the start position) and the start in it,
        its speed within [0, v_max]."""
        at = (float(origin[0]), float(origin[1])) if origin is not None else (start[0], start[1])
        frame = EdgeFrame(at, goal)
        x0 = frame.to_edge(start)
        x0[V] = min(max(x0[V], 0.0), v_max)
        return frame, x0

    def _batch_plan(
        self, edge: Hashable, x0: np.ndarray, length: float, v_max: float, alpha_hat: float,
        soc_ref: float, time_budget: float | None, cached: bool,
    ) -> dict[str, Any]:  # fmt: skip
        """Eq. (batch) from the edge-frame start ``x0``: a cached plan that meets SOC_ref with
        today's α̂ if ``cached`` and the settings allow, else solved (and kept if it is a
        SOC-free optimum)."""
        use_cache = cached and self.settings.batch_cache
        if use_cache:
            t0 = time.perf_counter()
            tol = self.batch.soc_tolerance(alpha_hat)
            found = self.plan_cache.lookup(edge, x0, v_max, alpha_hat, soc_ref, tol)
            if found is not None:
                plan, states = found
                t_star = plan.time_continuous
                return {
                    "states": states,
                    "inputs": plan.inputs,
                    "time_continuous": t_star,
                    "deadline_violated": time_budget is not None and t_star > time_budget + 1e-9,
                    "soc_violated": False,
                    "solver_failed": False,
                    "soc_relaxed": False,
                    "solver_fallback": False,
                    "solve_ms": (time.perf_counter() - t0) * 1e3,
                    "intervals": plan.intervals,
                    "cached": True,
                }
        r = self.batch.solve(x0, length, v_max, alpha_hat, soc_ref, time_budget)
        r["cached"] = False
        if use_cache and not r["solver_failed"]:
            entry = CachedPlan(
                r["states"], r["inputs"], r["time_continuous"], r["intervals"],
                r["solver_fallback"],
            )  # fmt: skip
            self.plan_cache.keep(edge, v_max, entry, soc_ref, r["soc_relaxed"])
        return r

    def replay_departure(
        self, edge: Hashable, start: np.ndarray, goal: tuple[float, float], soc_ref: float,
        v_max: float, alpha_hat: float, origin: tuple[float, float] | None = None,
    ) -> None:  # fmt: skip
        """A departure of a restored history, for the plan cache only: the lookup, and on a
        miss the solve and what is kept, as :meth:`begin_edge` did then (same start, α̂ and
        SOC_ref: the same bits), so a resumed run's cache is an uninterrupted run's."""
        if not self.settings.batch_cache:
            return
        frame, x0 = self._departure_frame(_check_state("start", start), goal, v_max, origin)
        self._batch_plan(edge, x0, frame.length, v_max, alpha_hat, soc_ref, None, cached=True)

    # -- step -------------------------------------------------------------------------------
    def is_arrived(self, state: np.ndarray) -> bool:
        """At the node: within node_tolerance of the goal and slower than stop_speed."""
        s = self.settings
        g = self._frame.goal
        return (
            math.hypot(state[0] - g[0], state[1] - g[1]) <= s.node_tolerance
            and state[V] <= s.stop_speed
        )

    def step(self, state: np.ndarray) -> tuple[np.ndarray, Plan0]:
        """One control step: eq. (lmpc) from the current state; returns u0(k) and π0(k)."""
        if not self._active:
            raise RuntimeError("step: call begin_edge first")
        s, k = self.settings, self._k
        x = self._frame.to_edge(state)
        ss_pts, val, lo = self._ss.local(self._query, s.ss_points, _NN_WEIGHTS)
        # λ warm start: all weight on the point nearest the query
        lam0 = self._w[2 * s.horizon : 2 * s.horizon + self.lmpc.k]
        lam0[:] = 0.0
        lam0[int(self._ss.local_dist.argmin())] = 1.0
        p = self.lmpc.fill_params(x, self._alpha, ss_pts, val, self._frame.length)
        iters = s.rti_first_iterations if k == 0 else s.rti_iterations
        t0 = time.perf_counter()
        if k in self.fail_steps:  # test hook: treat this step's solve as failed
            ok, w, xp = False, self._w, np.empty((0, NX))
        else:
            w, xp, ok = self.lmpc.solve(self._w, p, self._bounds, iters)
        self.solve_ms.append((time.perf_counter() - t0) * 1e3)
        if ok:
            u, plan = self._accept(k, w, xp, lo)
        else:
            u, plan = self._fallback(k, x)
        self._executed.append(np.asarray(state, dtype=float))
        self._inputs.append(u)
        self._k += 1
        return u, plan

    def _accept(
        self, k: int, w: np.ndarray, xp: np.ndarray, lo: np.ndarray
    ) -> tuple[np.ndarray, Plan0]:
        n, kk = self.lmpc.n, self.lmpc.k
        lam = w[2 * n : 2 * n + kk]
        traj_id, idx = SafeSet.column(lo, int(np.argmax(lam)), self.settings.ss_points)
        plan = self._plan(k, "lmpc", w[: 2 * n].reshape(n, NU), xp, traj_id, idx)
        self._last = (k, w, xp, plan)
        # warm start of the next step: the shifted solution, the terminal state as NN query
        u = w[: 2 * n].reshape(n, NU)
        nxt = np.empty_like(w)
        nxt[: 2 * n - NU] = w[NU : 2 * n]
        nxt[2 * n - NU : 2 * n] = 0.0
        nxt[2 * n : 2 * n + kk] = lam
        nxt[2 * n + kk :] = self.lmpc.w_slack
        self._w = nxt
        self._query = xp[-1]
        return u[0].copy(), plan

    def _plan(
        self,
        k: int,
        source: str,
        head_u: np.ndarray,
        head_x: np.ndarray,
        traj_id: int,
        idx: int,
    ) -> Plan0:
        a = self._ss.active[traj_id]
        n_steps = int(a.value[idx])
        tail_x = a.states[idx : idx + n_steps + 1]
        tail_d = a.dist_to_go[idx : idx + n_steps + 1]
        soc_arr = float(head_x[-1, SOC] - self._alpha * a.dist_to_go[idx])
        return Plan0(
            k=k,
            source=source,
            head_inputs=head_u,
            head_states=head_x,
            tail_inputs=a.inputs[idx : idx + n_steps],
            tail_states=tail_x,
            tail_dist=tail_d,
            alpha_hat=self._alpha,
            frame=self._frame,
            arrival_step=k + self._head_arrival(head_x, n_steps),
            soc_arrival=soc_arr,
        )

    def _head_arrival(self, head_x: np.ndarray, tail_steps: int) -> int:
        """Steps from now to arrival: inside the head if it already reaches the node."""
        n = int(head_x.shape[0]) - 1
        if tail_steps > 0:
            return n + tail_steps
        s = self.settings
        at = (np.hypot(head_x[:, 0] - self._frame.length, head_x[:, 1]) <= s.node_tolerance) & (
            head_x[:, V] <= s.stop_speed
        )
        return int(np.argmax(at)) if at.any() else n

    def _fallback(self, k: int, x: np.ndarray) -> tuple[np.ndarray, Plan0]:
        n = self.lmpc.n
        self.counters.failures += 1
        if self._last is not None and k - self._last[0] < n:
            k0, w, xp, last_plan = self._last
            j = k - k0
            u_all = w[: 2 * n].reshape(n, NU)
            self.counters.shifted += 1
            self._w = np.concatenate(
                [np.vstack([u_all[j + 1 :], np.zeros((j + 1, NU))]).ravel(), w[2 * n :]]
            )
            plan = Plan0(
                k=k,
                source="shifted",
                head_inputs=u_all[j:],
                head_states=xp[j:],
                tail_inputs=last_plan.tail_inputs,
                tail_states=last_plan.tail_states,
                tail_dist=last_plan.tail_dist,
                alpha_hat=self._alpha,
                frame=self._frame,
                arrival_step=last_plan.arrival_step,
                soc_arrival=last_plan.soc_arrival,
            )
            return u_all[j].copy(), plan
        # the batch plan: its input at the nearest batch state
        self.counters.batch += 1
        bt = self._batch_traj
        i = _nearest(bt, x)
        if (
            x[V] <= self.settings.stop_speed
            and self._at_node(bt.states[i])
            and not self._at_node(x)
        ):
            # at rest off the node, nearest to the plan's final (braking) states: their
            # "brake" would hold the vehicle there for good, so solve eq. (batch) again from
            # here (a plan of a few steps; once per stop, the new plan starts where we are)
            bt = self._replan_batch(x)
            i = _nearest(bt, x)
        if i < bt.steps:
            u = bt.inputs[i].copy()
        else:  # past the end of the plan: brake to rest
            u = np.array([max(-self.settings.a_max, -x[V] / self.settings.dt), 0.0])
        self._query = bt.states[min(i + n, bt.steps)]
        return u, self._batch_plan0(k, bt, i, x[SOC])

    def _batch_plan0(self, k: int, bt: StoredTrajectory, i: int, soc: float) -> Plan0:
        """π0 of the batch fallback: the rest of the batch plan from its state i."""
        dv = np.concatenate([bt.states[:-1, V] * self.settings.dt, [0.0]])
        dist = np.cumsum(dv[::-1])[::-1]  # Σ_{j>=i} v_j dt
        head_x = bt.states[i : i + 1].copy()
        head_x[0, SOC] = soc
        return Plan0(
            k=k,
            source="batch",
            head_inputs=np.zeros((0, NU)),
            head_states=head_x,
            tail_inputs=bt.inputs[i:],
            tail_states=bt.states[i:],
            tail_dist=dist[i:],
            alpha_hat=self._alpha,
            frame=self._frame,
            arrival_step=k + bt.steps - i,
            soc_arrival=float(soc - self._alpha * dist[i]),
        )

    def _at_node(self, x_edge: np.ndarray) -> bool:
        return math.hypot(x_edge[0] - self._frame.length, x_edge[1]) <= self.settings.node_tolerance

    def _replan_batch(self, x_edge: np.ndarray) -> StoredTrajectory:
        """Eq. (batch) from the current state; replaces the plan the batch fallback follows."""
        x0 = x_edge.copy()
        x0[V] = min(max(x0[V], 0.0), self._v_max)
        r = self.batch.solve(x0, self._frame.length, self._v_max, self._alpha, self._soc_ref)
        self.counters.replans += 1
        self._batch_traj = StoredTrajectory(r["states"], r["inputs"])
        return self._batch_traj

    # -- end --------------------------------------------------------------------------------
    def end_edge(self, trajectory: EdgeTrajectory | None = None) -> StoredTrajectory | None:
        """Close the edge begun last and :meth:`store` its executed trajectory.

        Without ``trajectory`` the states seen by ``step`` are used."""
        edge, frame = self.close_edge()
        return self.store(edge, frame, trajectory if trajectory is not None else self.executed())

    def close_edge(self) -> tuple[Hashable, EdgeFrame]:
        """End the edge begun last (``step`` is refused until the next ``begin_edge``);
        returns its key and frame."""
        if not self._active:
            raise RuntimeError("end_edge: call begin_edge first")
        self._active = False
        return self._edge, self._frame

    def store(
        self, edge: Hashable, frame: EdgeFrame, trajectory: EdgeTrajectory
    ) -> StoredTrajectory | None:
        """SS^{r+1} = SS^r ∪ the trajectory (world frame) if it ends at the node of ``frame``:
        a trajectory that never reached the node is not a safe one. Also for a traversal
        driven before (a restored history), so no edge need be active."""
        states = np.asarray(trajectory.states, dtype=float)
        inputs = np.asarray(trajectory.inputs, dtype=float)
        if states.shape[0] != inputs.shape[0] + 1 or states.shape[0] < 2:
            raise ValueError("trajectory: need n+1 states and n inputs (n >= 1)")
        end, s = states[-1], self.settings
        at_node = math.hypot(end[0] - frame.goal[0], end[1] - frame.goal[1]) <= s.node_tolerance
        if not (at_node and end[V] <= s.stop_speed):
            return None
        ss = self.safe_sets.setdefault(edge, SafeSet(s.ss_memory))
        ss.length = frame.length
        stored = StoredTrajectory(frame.to_edge(states), inputs)
        ss.add(stored)
        return stored

    def executed(self) -> EdgeTrajectory:
        return EdgeTrajectory(np.array(self._executed), np.array(self._inputs).reshape(-1, NU))

    def force_failures(self, steps: Iterable[int]) -> None:
        """Test hook: the LMPC solves at these step indices are treated as failed."""
        self.fail_steps = set(steps)
