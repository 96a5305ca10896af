"""DM0 batch problem, eqs. (llocgen) and (batch): minimum time to the next node, once per edge.

Formulation (edge frame, goal at (L, 0)): free final time T with a fixed number M of Euler
intervals of length h = T/M of eq. (CTdyn) with α̂,

    min_{T, x, u}  T + ε Σ h ‖u_t‖²
    s.t.  x_0 = x̂0,  x_{t+1} = x_t + h f(x_t, u_t, α̂),  x_t ∈ X (V_max of the edge),  u_t ∈ U,
          (z_M, y_M) = (L, 0),  v_M = 0  (at the node and at rest),  soc_M >= SOC_ref.

Because T is minimised, the deadline T <= k_ref of eq. (llocgen) is feasible exactly when the
unconstrained optimum T* <= k_ref, so it is checked on T* and reported in the plan status, never
imposed (one solve instead of two). The solution is resampled on the dt grid (K = ceil(T*/dt)
steps, linear interpolation of the states in time, inputs from the differences of v and θ);
the resampled states initialise the safe set with V = steps-to-go.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from controllers.dynamics import NU, NX, SOC, THETA, Constraints, V, euler_floats, euler_step
from controllers.settings import Level0Settings

_SOC_OFF = -1e6  # soc_ref value that switches the SOC constraint off
_RESAMPLE_PATH_TOL = 0.02  # m of path: how far below SOC_ref (× α̂) still counts as meeting it
# IPOPT's defaults of the constraint violations it accepts at termination (SOC-% here)
_IPOPT_VIOL_TOL = {"constr_viol_tol": 1e-4, "acceptable_constr_viol_tol": 1e-2}


def raise_if_interrupted(stats: dict[str, Any]) -> None:
    """Re-raise a Ctrl-C that IPOPT swallowed.

    CasADi polls for SIGINT while IPOPT runs and turns it into an exception inside the
    solve, which IPOPT reports as ``NonIpopt_Exception_Thrown`` (a warning, a failed solve
    and no KeyboardInterrupt): the batch problem would count it as a failure and retry
    without its SOC row. Our NLPs are plain SX expressions without callbacks, so no other
    non-IPOPT exception can arise in them.
    """
    if stats.get("return_status") == "NonIpopt_Exception_Thrown":
        raise KeyboardInterrupt("interrupted during an IPOPT solve")


def call_keeping_ctrl_c(solver: Callable[..., dict[str, Any]], **args: object) -> dict[str, Any]:
    """``solver(**args)``, re-raising a Ctrl-C that arrived during the call.

    CasADi's interrupt check runs Python's SIGINT handler inside the solve; the
    KeyboardInterrupt it raises there is printed and dropped by fatrop, which carries on
    (measured: a loop of solves kept running). So while the solve runs, a Ctrl-C is only
    noted, and raised once it returns. Only where Python's own Ctrl-C is in force, and only
    in the main thread (the only one that receives signals); elsewhere a plain call.
    """
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        return solver(**args)
    pressed: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, _frame: pressed.append(signum))
    try:
        out = solver(**args)
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if pressed:
        raise KeyboardInterrupt("interrupted during a batch solve")
    return out


def analytic_min_time(distance: float, v_max: float, a_max: float) -> float:
    """Straight-line bang-bang minimum time from rest to rest: accelerate, cruise, brake."""
    if distance <= 0:
        return 0.0
    if distance >= v_max**2 / a_max:
        return 2.0 * v_max / a_max + (distance - v_max**2 / a_max) / v_max
    return 2.0 * math.sqrt(distance / a_max)


def _bang_bang(t: np.ndarray, distance: float, v_max: float, a_max: float) -> np.ndarray:
    """(s, v) of the straight-line bang-bang profile at times t, shape (len(t), 2)."""
    v_pk = min(v_max, math.sqrt(distance * a_max))
    t1 = v_pk / a_max
    total = analytic_min_time(distance, v_max, a_max)
    tc = total - 2.0 * t1
    t = np.clip(t, 0.0, total)
    s = np.where(
        t < t1,
        0.5 * a_max * t**2,
        np.where(
            t < t1 + tc,
            0.5 * a_max * t1**2 + v_pk * (t - t1),
            distance - 0.5 * a_max * (total - t) ** 2,
        ),
    )
    v = np.where(t < t1, a_max * t, np.where(t < t1 + tc, v_pk, a_max * (total - t)))
    return np.stack([s, v], axis=1)


class BatchOCP:
    """The batch problem; one solver instance per back end and interval count M, built on
    first use. With ``batch_solver = "fatrop"`` a problem fatrop fails is solved again on
    IPOPT (the same problem, the same start) before it counts as failed; the plan says so
    (``solver_fallback``)."""

    def __init__(self, settings: Level0Settings | None = None) -> None:
        self.settings = settings or Level0Settings()
        self._solvers: dict[tuple[str, int], ca.Function] = {}

    def _backends(self) -> tuple[str, ...]:
        """The back ends in the order tried: the chosen one, then IPOPT if it was not."""
        return ("fatrop", "ipopt") if self.settings.batch_solver == "fatrop" else ("ipopt",)

    def _solver(self, m: int, kind: str = "ipopt") -> ca.Function:
        if (kind, m) in self._solvers:
            return self._solvers[kind, m]
        if kind == "fatrop":
            self._solvers[kind, m] = self._fatrop_solver(m)
            return self._solvers[kind, m]
        s = self.settings
        t_f = ca.SX.sym("T")
        x = ca.SX.sym("x", NX, m + 1)
        u = ca.SX.sym("u", NU, m)
        x0 = ca.SX.sym("x0", NX)
        length, alpha, soc_ref = ca.SX.sym("L"), ca.SX.sym("alpha"), ca.SX.sym("soc_ref")
        h = t_f / m
        g = [x[:, 0] - x0]
        for t in range(m):
            g.append(x[:, t + 1] - euler_step(x[:, t], u[:, t], alpha, h))
        g += [x[0, m] - length, x[1, m], x[V, m], x[SOC, m] - soc_ref]
        f = t_f + 1e-5 * h * ca.sumsqr(u)
        nlp = {
            "x": ca.veccat(t_f, x, u),
            "p": ca.veccat(x0, length, alpha, soc_ref),
            "f": f,
            "g": ca.veccat(*g),
        }
        opts = {"print_time": False, **{f"ipopt.{k}": v for k, v in s.ipopt_options.items()}}
        opts.setdefault("ipopt.sb", "yes")
        solver = ca.nlpsol(f"batch_{m}", "ipopt", nlp, opts)
        self._solvers[kind, m] = solver
        return solver

    def _fatrop_solver(self, m: int) -> ca.Function:
        """The same problem stage by stage for fatrop's structure detection: variables
        [x_k, T_k, u_k] per stage with T_{k+1} = T_k (T carried as a state, since fatrop needs
        every constraint to couple at most two neighbouring stages), the same dynamics, end
        rows and cost (docs/level0.md)."""
        xs = [ca.SX.sym(f"x{k}", NX + 1) for k in range(m + 1)]
        us = [ca.SX.sym(f"u{k}", NU) for k in range(m)]
        x0 = ca.SX.sym("x0", NX)
        length, alpha, soc_ref = ca.SX.sym("L"), ca.SX.sym("alpha"), ca.SX.sym("soc_ref")
        w, g, eq = [], [], []
        f = xs[m][NX]
        for k in range(m + 1):
            w.append(xs[k])
            if k == 0:
                g.append(xs[0][:NX] - x0)
                eq += [True] * NX
            if k < m:
                w.append(us[k])
                h = xs[k][NX] / m
                f += 1e-5 * h * ca.sumsqr(us[k])
                nxt = ca.vertcat(euler_step(xs[k][:NX], us[k], alpha, h), xs[k][NX])
                g.append(xs[k + 1] - nxt)
                eq += [True] * (NX + 1)
        end = xs[m]
        g += [end[0] - length, end[1], end[V], end[SOC] - soc_ref]
        eq += [True, True, True, False]
        nlp = {
            "x": ca.veccat(*w),
            "p": ca.veccat(x0, length, alpha, soc_ref),
            "f": f,
            "g": ca.veccat(*g),
        }
        # IPOPT's tolerance and iteration cap, so the two back ends compare like for like
        ip = self.settings.ipopt_options
        opts: dict[str, Any] = {
            "print_time": False,
            "structure_detection": "auto",
            "equality": eq,
            "fatrop.print_level": 0,
            "fatrop.tol": float(ip.get("tol", 1e-8)),
            "fatrop.max_iter": int(ip.get("max_iter", 1000)),
        }
        return ca.nlpsol(f"batch_fatrop_{m}", "fatrop", nlp, opts)

    def _pack(
        self, m: int, t: float, xs: np.ndarray, us: np.ndarray, kind: str = "ipopt"
    ) -> np.ndarray:
        """The decision vector (or its bounds) of back end ``kind``'s layout from T, x (m+1
        rows) and u (m rows)."""
        if kind == "fatrop":
            stages = [np.concatenate([xs[k], [t], us[k]]) for k in range(m)]
            return np.concatenate([*stages, xs[m], [t]])
        return np.concatenate([[t], xs.ravel(), us.ravel()])

    def _unpack(self, m: int, w: np.ndarray, kind: str = "ipopt") -> tuple[float, np.ndarray]:
        """T and the states (m+1 rows) of a decision vector of back end ``kind``'s layout."""
        if kind == "fatrop":
            stage = NX + 1 + NU
            xs = np.array([w[k * stage : k * stage + NX] for k in range(m + 1)])
            return float(w[m * stage + NX]), xs
        return float(w[0]), w[1 : 1 + NX * (m + 1)].reshape(m + 1, NX)

    def _rows(self, m: int, kind: str = "ipopt") -> int:
        """Constraint rows of back end ``kind``'s problem (the last is SOC_T >= SOC_ref)."""
        per_stage = NX + 1 if kind == "fatrop" else NX
        return NX + per_stage * m + 4

    def intervals_for(self, t_guess: float) -> int:
        s = self.settings
        for m in s.batch_intervals:
            if t_guess / m <= s.batch_max_interval:
                return m
        return s.batch_intervals[-1]

    def _guess(
        self, x0: np.ndarray, length: float, v_max: float, m: int
    ) -> tuple[float, np.ndarray, np.ndarray]:
        """Turn on the spot towards the goal, then the straight bang-bang profile."""
        s = self.settings
        dz, dy = length - x0[0], -x0[1]
        dist = math.hypot(dz, dy)
        heading = math.atan2(dy, dz)
        dth = heading - x0[THETA]
        t_turn = abs(dth) / s.delta_max
        t_f = t_turn + analytic_min_time(dist, v_max, s.a_max) + 0.1
        t = np.linspace(0.0, t_f, m + 1)
        sv = _bang_bang(t - t_turn, dist, v_max, s.a_max)
        xs = np.zeros((m + 1, NX))
        xs[:, 0] = x0[0] + sv[:, 0] * math.cos(heading)
        xs[:, 1] = x0[1] + sv[:, 0] * math.sin(heading)
        xs[:, THETA] = x0[THETA] + dth * np.clip(t / max(t_turn, 1e-9), 0.0, 1.0)
        xs[:, V] = sv[:, 1]
        xs[:, SOC] = x0[SOC]
        us = np.zeros((m, NU))
        us[:, 0] = np.diff(xs[:, V]) / (t_f / m)
        us[:, 1] = np.diff(xs[:, THETA]) / (t_f / m)
        return t_f, xs, us

    def solve(
        self,
        x0: np.ndarray,
        length: float,
        v_max: float,
        alpha_hat: float,
        soc_ref: float,
        time_budget: float | None = None,
    ) -> dict[str, Any]:
        """Solve in the edge frame; returns plain arrays on the dt grid and the status flags."""
        s = self.settings
        cons = Constraints(v_max, s.a_max, s.delta_max)
        t_guess, _, _ = self._guess(x0, length, v_max, 2)
        m = self.intervals_for(t_guess)
        t_g, xs_g, us_g = self._guess(x0, length, v_max, m)
        t0 = time.perf_counter()
        # SOC_ref provably out of reach: the solve with SOC_T >= SOC_ref can only fail (after
        # many iterations, ~5x a normal solve), so go straight to the solve without the row;
        # the same answer as failing first, since both start from x_init
        soc_violated = self.soc_out_of_reach(x0, length, alpha_hat, soc_ref)
        soc_relaxed = fallback = False
        sol, solved_by = None, "ipopt"
        laid: dict[str, tuple[np.ndarray, ...]] = {}  # each back end's layout, built once
        for soc_param in (_SOC_OFF,) if soc_violated else (soc_ref, _SOC_OFF):
            p = np.concatenate([x0, [length, alpha_hat, soc_param]])
            for kind in self._backends():
                if kind not in laid:
                    laid[kind] = self._layout(m, kind, (t_g, xs_g, us_g), cons)
                out = self._call(m, kind, p, laid[kind])
                if out is not None:
                    sol, solved_by = out, kind
                    soc_relaxed = soc_param == _SOC_OFF
                    fallback = kind != self._backends()[0]
                    break
            if sol is not None:
                break
            # retry without SOC_T >= SOC_ref (the delivered plan decides the flag below)
        solve_ms = (time.perf_counter() - t0) * 1e3
        solver_failed = sol is None
        if sol is None:
            # the guess (turn, then bang-bang) is the plan, sampled on the dt grid itself: on
            # the OCP's grid a long slow edge has intervals of seconds, and the linear
            # interpolation of v across them smears acceleration and braking, so the
            # re-simulated plan ended ~1 m off the node (240 m at 0.5 m/s), where the LMPC,
            # aiming at the plan's last state, parked for good
            fine = max(1, math.ceil(t_g / s.dt))
            t_star, xs, _ = self._guess(x0, length, v_max, fine)
            xs[-1, :2], xs[-1, V] = (length, 0.0), 0.0
        else:
            t_star, xs = self._unpack(m, sol, solved_by)
        states, inputs = self.resample(t_star, xs, cons, alpha_hat)
        # The flag says whether the *delivered* plan falls short of SOC_ref, beyond what
        # resampling onto the dt grid moves its arrival (≤ α̂ × ~7 mm measured): a free solve
        # that happens to meet SOC_ref is not a violation, a grid round-off neither
        soc_violated = not solver_failed and (
            states[-1, SOC] < soc_ref - self.soc_tolerance(alpha_hat)
        )
        deadline_violated = time_budget is not None and t_star > time_budget + 1e-9
        return {
            "states": states,
            "inputs": inputs,
            "time_continuous": t_star,
            "deadline_violated": bool(deadline_violated),
            "soc_violated": bool(soc_violated),
            "solver_failed": solver_failed,
            # the plan was solved without SOC_T >= SOC_ref: that row was out of reach, or its
            # solve failed (then the plan may still meet SOC_ref; soc_violated says)
            "soc_relaxed": soc_relaxed,
            # the chosen back end (fatrop) failed this problem and IPOPT solved it
            "solver_fallback": fallback,
            "solve_ms": solve_ms,
            "intervals": m,
        }

    @staticmethod
    def soc_tolerance(alpha_hat: float) -> float:
        """How far below SOC_ref a plan on the dt grid still meets it: what resampling moves
        the arrival (α̂ × a path of 2 cm)."""
        return alpha_hat * _RESAMPLE_PATH_TOL

    def _layout(
        self, m: int, kind: str, guess: tuple[float, np.ndarray, np.ndarray], cons: Constraints
    ) -> tuple[np.ndarray, ...]:
        """Back end ``kind``'s start and bounds: (x_init, lbx, ubx, lbg, ubg)."""
        xlo, xhi = cons.state_bounds()
        ulo, uhi = cons.input_bounds()
        lbx = self._pack(m, 1e-3, np.tile(xlo, (m + 1, 1)), np.tile(ulo, (m, 1)), kind)
        ubx = self._pack(m, 1e5, np.tile(xhi, (m + 1, 1)), np.tile(uhi, (m, 1)), kind)
        ng = self._rows(m, kind)
        lbg, ubg = np.zeros(ng), np.zeros(ng)
        ubg[-1] = np.inf
        return self._pack(m, *guess, kind), lbx, ubx, lbg, ubg

    def _call(
        self, m: int, kind: str, p: np.ndarray, laid: tuple[np.ndarray, ...]
    ) -> np.ndarray | None:
        """One solve on back end ``kind`` from its layout; its solution, None if it failed."""
        x_init, lbx, ubx, lbg, ubg = laid
        solver = self._solver(m, kind)
        if kind == "fatrop":  # IPOPT reports a Ctrl-C in its stats, fatrop not
            out = call_keeping_ctrl_c(solver, x0=x_init, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        else:
            out = solver(x0=x_init, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
        raise_if_interrupted(stats)
        return np.asarray(out["x"]).ravel() if stats["success"] else None

    def soc_out_of_reach(
        self, x0: np.ndarray, length: float, alpha_hat: float, soc_ref: float
    ) -> bool:
        """SOC_T >= SOC_ref infeasible by more than IPOPT could ever accept.

        With v >= 0 the Euler steps cover a path h Σ v_t at least as long as the straight line
        to the node, and the SOC falls by α̂ h Σ v_t, so SOC_T <= SOC_0 − α̂ · distance. The
        margin is 5× the largest constraint violation IPOPT accepts at termination."""
        opts = self.settings.ipopt_options
        margin = 5.0 * max(float(opts.get(k, v)) for k, v in _IPOPT_VIOL_TOL.items())
        dist = math.hypot(length - x0[0], x0[1])
        return bool(x0[SOC] - alpha_hat * dist < soc_ref - margin)

    def resample(
        self, t_star: float, xs: np.ndarray, cons: Constraints, alpha: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory on the dt grid: states interpolated linearly in time (K = ceil(T*/dt)
        steps); inputs = differences of v and θ over dt (inside U, since interpolation keeps
        slopes within the OCP's bounds); then the dt-Euler model is re-simulated with those
        inputs, so every stored state is exactly reachable by m̂0. v and θ end exactly where the
        OCP ends (at rest); the position ends within a few cm of the node (the forward-Euler
        errors of accelerating and braking cancel)."""
        dt = self.settings.dt
        k = max(1, math.ceil(t_star / dt - 1e-6))
        t_src = np.linspace(0.0, t_star, xs.shape[0])
        t_dst = np.minimum(np.arange(k + 1) * dt, t_star)
        interp = np.column_stack([np.interp(t_dst, t_src, xs[:, i]) for i in range(NX)])
        interp[-1] = xs[-1]
        inputs = cons.clip_input(
            np.column_stack([np.diff(interp[:, V]) / dt, np.diff(interp[:, THETA]) / dt])
        )
        # re-simulate on the dt grid so the safe set holds states the dt-Euler model can follow
        z, y, theta, v, soc = interp[0].tolist()
        rows = [(z, y, theta, v, soc)]
        for a, delta in inputs.tolist():  # on floats: numpy's per-call cost, ~100 steps an edge
            z, y, theta, v, soc = euler_floats(z, y, theta, v, soc, a, delta, alpha, dt)
            rows.append((z, y, theta, v, soc))
        states = np.array(rows)
        states[-1, V] = 0.0
        return states, inputs
