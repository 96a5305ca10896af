"""DM0 learning MPC, eq. (lmpc): N steps from x̂0(k) into the convex hull of K safe-set points.

    min_{u, λ}  Σ_j λ_j V_j + w_g Σ_{t=1}^{N} (L − z_t) + w_a Σ_t a_t² + w_δ Σ_t δ_t²
    s.t.  x_0 = x̂0(k),  x_{t+1} = m̂0(x_t, u_t)   (Euler eq. CTdyn with α̂, eliminated),
          x_t ∈ X, u_t ∈ U,
          [z, y]_N = Σ_j λ_j [z, y]_j + σ,  [θ, v]_N = Σ_j λ_j [θ, v]_j,   (eqs. lmpcss, ss2)
          SOC_N + ε >= Σ_j λ_j SOC̄_j,  ε >= 0                            (eq. lmpcss_soc)
          λ >= 0, Σ_j λ_j = 1,   cost + ρ ‖σ‖² + w_ε ε.

σ is a stiff quadratic slack (ρ = 1e4 per m², so σ stays at the 1e-4 m level): at rest near
the node the lateral position cannot move within the horizon, the terminal rows become
linearly dependent, and qpOASES stops with a TQ-factorisation error without it.

ε is an exact (L1) penalty on eq. (lmpcss_soc): with w_ε = 100 per SOC-% above any multiplier
of that row (a step saved is worth 1, and a step costs well under 0.1 SOC-% of path), ε = 0
whenever the row can hold, so the LMPC is unchanged then. It matters when the true α exceeds
α̂: the plant spends more than m̂0 predicts, the SOC still needed (SOC_ref + α̂ · distance to
go) overtakes the SOC left, and no input can restore it (energy per metre does not depend on
the input). As a hard row the QP then either became infeasible (qpOASES failed every step and
the batch-plan fallback held the vehicle at rest off the node) or was "met" by standing still
and claiming, through σ, a terminal point farther on, which needs less SOC (the vehicle stopped
metres short). With ε the LMPC drives to the node with the smallest deficit, the best the plant
allows; σ buys at most w_ε α̂ / (2ρ) (~2 mm) of it. (w_ε = 1e3 was too stiff for the
one-iteration RTI: its first-order model of steering made the vehicle weave to "save" SOC.)

The stage cost h of the paper is 1 per step until the node is reached, a constant N over the
horizon while the node is farther than N steps; the small goal-distance term breaks the tie
once it is closer (then many trajectories end at the node with V = 0): the along-track
distance still to go, summed over the horizon, rewards arriving early, and it points the same
way as V far from the node (progress lowers both), so it does not bias the route.

The states are eliminated (single shooting over N = 10 steps is well conditioned), which leaves
a dense QP of 2N + K + 3 variables. Back ends, all built ONCE here and called with new parameters:
``rti`` — real-time iteration: one Gauss-Newton SQP step per control step, the QP solved by
``conic`` (qpOASES by default), linearisation and QP fused in one CasADi Function; with
``qp_solver = "daqp"`` the linearisation is one CasADi call into preallocated arrays and the
QP goes to DAQP (a dual active-set solver for dense QPs) through its reusable workspace,
hot-started from the previous step's active set along an edge; a QP DAQP fails is solved
again on the fused qpOASES call (counted, ``qp_fallbacks``);
``ipopt`` — the same NLP solved to convergence every step (reference).
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

from controllers.batch import raise_if_interrupted
from controllers.dynamics import NU, NX, SOC, THETA, V, euler_step
from controllers.settings import Level0Settings

_DAQP_INF = 1e30  # DAQP's default infinity (its settings' "inf")


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence the C-level stdout while qpOASES prints its licence banner."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(devnull)
        os.close(saved)


class LMPC:
    def __init__(self, settings: Level0Settings | None = None) -> None:
        self.settings = s = settings or Level0Settings()
        n, k = s.horizon, s.ss_size
        self.n, self.k = n, k
        u = ca.SX.sym("u", NU, n)
        lam = ca.SX.sym("lam", k)
        sigma = ca.SX.sym("sigma", 2)  # slack of the terminal position, see module docstring
        eps = ca.SX.sym("eps")  # exact-penalty slack of eq. (lmpcss_soc), see module docstring
        x0 = ca.SX.sym("x0", NX)
        alpha = ca.SX.sym("alpha")
        ss = ca.SX.sym("S", k, NX)
        val = ca.SX.sym("V", k)
        length = ca.SX.sym("L")
        xs = [x0]
        for t in range(n):
            xs.append(euler_step(xs[-1], u[:, t], alpha, s.dt))
        x = ca.horzcat(*xs)
        g = ca.veccat(
            ca.vec(x[THETA : SOC + 1, 1:]),
            x[:2, n] - ss[:, :2].T @ lam - sigma,
            x[2:4, n] - ss[:, 2:4].T @ lam,
            x[SOC, n] + eps - ss[:, SOC].T @ lam,
            ca.sum1(lam) - 1.0,
        )
        resid = ca.veccat(
            np.sqrt(s.accel_weight) * u[0, :],
            np.sqrt(s.steer_weight) * u[1, :],
            np.sqrt(s.terminal_slack_weight) * sigma,
        )
        w = ca.veccat(u, lam, sigma, eps)
        p = ca.veccat(x0, alpha, ss, val, length)
        f = (
            val.T @ lam
            + s.goal_weight * ca.sum2(length - x[0, 1:])
            + ca.sumsqr(resid)
            + s.soc_slack_weight * eps
        )
        self.nw, self.ng, self.np = w.numel(), g.numel(), p.numel()
        self.cold_retries = 0  # failed hot starts solved again cold (see solve)
        self.qp_fallbacks = 0  # QPs DAQP failed and qpOASES solved (qp_solver "daqp")
        self.w_slack = np.zeros(3)  # warm start of [σ, ε]
        self.predict = ca.Function("predict", [w, p], [x.T])
        if s.backend == "rti":
            jr = ca.jacobian(resid, w)
            hess = 2.0 * jr.T @ jr + s.hessian_regularisation * ca.SX.eye(self.nw)
            jac = ca.jacobian(g, w)
            lin = ca.Function("lin", [w, p], [g, jac, ca.gradient(f, w), hess])
            self._jac_sparsity = jac.sparsity()
            self._graph = self._qp_data(lin)
            # inputs (w, p, lbg, ubg, lbw, ubw) and outputs (w⁺, predicted states, column-major)
            sizes = (self.nw, self.np, self.ng, self.ng, self.nw, self.nw)
            self._args = tuple(np.zeros(m) for m in sizes)
            self._w_out, self._x_out = np.zeros(self.nw), np.zeros(NX * (n + 1))
            self._bounds_in_args: tuple[np.ndarray, ...] | None = None
            self._p = self._args[1]  # fill_params writes the parameters in place
            self._daqp: Any = None
            if s.qp_solver == "daqp":
                self._setup_daqp(w, p, g, jac, ca.gradient(f, w), hess)
            self._build_step()
        else:
            opts = {"print_time": False, **{f"ipopt.{a}": b for a, b in s.ipopt_options.items()}}
            opts.setdefault("ipopt.sb", "yes")
            self._p = np.zeros(self.np)
            self._nlp = ca.nlpsol("lmpc_nlp", "ipopt", {"x": w, "p": p, "f": f, "g": g}, opts)

    def _qp_data(self, lin: ca.Function) -> tuple[list[ca.MX], dict[str, ca.MX]]:
        """The fused Function's inputs (w, p, lbg, ubg, lbw, ubw) and the QP's data at w as
        MX expressions of them: the part of the graph that does not depend on the QP solver's
        instance, built once (building it took ~0.6 of the ~0.7 ms of a rebuild, measured)."""
        wm, pm = ca.MX.sym("w", self.nw), ca.MX.sym("p", self.np)
        lbg, ubg = ca.MX.sym("lbg", self.ng), ca.MX.sym("ubg", self.ng)
        lbw, ubw = ca.MX.sym("lbw", self.nw), ca.MX.sym("ubw", self.nw)
        gg, jj, gr, hh = lin(wm, pm)
        data = {
            "h": hh, "g": gr, "a": jj,
            "lba": lbg - gg, "uba": ubg - gg, "lbx": lbw - wm, "ubx": ubw - wm,
        }  # fmt: skip
        return [wm, pm, lbg, ubg, lbw, ubw], data

    def _build_step(self) -> None:
        """Fuse linearisation and QP into one Function (one Python→C++ call per iteration).

        Called in ``__init__`` and at every departure (:meth:`reset`), and after a failed QP,
        because qpOASES keeps a homotopy state across calls that a failed QP poisons for
        every later call. Only the QP solver and the Function around it are new each time:
        the QP's data come from the graph built once (:meth:`_qp_data`), so the Function is
        the same computation."""
        with _quiet():
            qp = ca.conic(
                "lmpc_qp",
                self._conic_solver,
                {"h": ca.Sparsity.dense(self.nw, self.nw), "a": self._jac_sparsity},
                self._qp_options(),
            )
        inputs, data = self._graph
        wm, pm = inputs[0], inputs[1]
        w_new = wm + qp.call(data)["x"]
        self._step = ca.Function(
            "lmpc_rti", inputs, [w_new, self.predict(w_new, pm)], {"error_on_fail": False}
        )
        # qpOASES: evaluate through a buffer bound to preallocated arrays. A plain call converts
        # six numpy inputs and two outputs (~0.1 ms per step, as much as the QP itself), and
        # the buffer's return code is CasADi's unified status of the QP, nonzero exactly when
        # stats()["success"] is False. Other QP solvers' interfaces return 0 whatever their
        # status (OSQP: measured), so they keep the plain call and its stats.
        self._buf = None
        if self._conic_solver == "qpoases":
            self._buf, self._eval = self._step.buffer()
            # (CasADi's stubs list the byte size that its SWIG typemap takes from the buffer)
            for i, a in enumerate(self._args):
                self._buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
            self._buf.set_res(0, memoryview(self._w_out))  # type: ignore[call-arg, arg-type]
            self._buf.set_res(1, memoryview(self._x_out))  # type: ignore[call-arg, arg-type]
        self.rebuilds = getattr(self, "rebuilds", -1) + 1
        self._fresh = True  # qpOASES prints its banner at the first call

    @property
    def _conic_solver(self) -> str:
        """The QP solver of the fused CasADi call: the setting's, qpOASES behind DAQP."""
        qp = self.settings.qp_solver
        return "qpoases" if qp == "daqp" else qp

    def _setup_daqp(
        self, w: ca.SX, p: ca.SX, g: ca.SX, jac: ca.SX, grad: ca.SX, hess: ca.SX
    ) -> None:
        """The DAQP path's linearisation as one CasADi call through a buffer bound to
        preallocated arrays: g, the Jacobian (written transposed, i.e. row-major, as DAQP
        reads it), the gradient and the dense Hessian; and the prediction likewise."""
        import daqp  # the optional QP solver of qp_solver = "daqp"

        nw, ng = self.nw, self.ng
        lin = ca.Function("lmpc_lin_dense", [w, p], [g, ca.densify(jac.T), grad, ca.densify(hess)])
        self._lin_fn = lin  # the buffer keeps no reference to its Function
        self._lin_buf, self._lin_eval = lin.buffer()
        self._g = np.zeros(ng)
        self._a = np.zeros((ng, nw))  # C order: row i is ∂g_i/∂w
        self._grad = np.zeros(nw)
        self._h = np.zeros((nw, nw))
        # bound to the arrays the step already fills: w in _args[0], w⁺ in _w_out, the
        # predicted states in _x_out (no copies per step)
        self._lin_buf.set_arg(0, memoryview(self._args[0]))  # type: ignore[call-arg, arg-type]
        self._lin_buf.set_arg(1, memoryview(self._args[1]))  # type: ignore[call-arg, arg-type]
        for i, a in enumerate((self._g, self._a, self._grad, self._h)):
            self._lin_buf.set_res(i, memoryview(a))  # type: ignore[call-arg, arg-type]
        self._pred_buf, self._pred_eval = self.predict.buffer()
        self._pred_buf.set_arg(0, memoryview(self._w_out))  # type: ignore[call-arg, arg-type]
        self._pred_buf.set_arg(1, memoryview(self._args[1]))  # type: ignore[call-arg, arg-type]
        self._pred_buf.set_res(0, memoryview(self._x_out))  # type: ignore[call-arg, arg-type]
        self._bu = np.zeros(nw + ng)
        self._bl = np.zeros(nw + ng)
        self._sense = np.zeros(nw + ng, dtype=np.int32)
        self._daqp = daqp.Model()
        # DAQP's reduction of the equality rows always on: at rest near the node the terminal
        # rows of eq. (lmpcss) become nearly dependent, and without it DAQP called one QP in
        # ten (measured on 200 paper runs) infeasible (exit -1) or cycling (-2) that qpOASES
        # solved; with it 1 of 1,562 steps on the replayed day (43 without), the solution
        # 10x closer to qpOASES's at p99 (bench_qp)
        settings = self._daqp.settings
        settings["eq_reduction"] = 1
        self._daqp.settings = settings
        self._daqp_warm = False

    def _daqp_iteration(self) -> bool:
        """One SQP iteration on DAQP from ``_args`` into ``_w_out``/``_x_out``; False if
        DAQP failed (nothing written)."""
        w, lbg, ubg, lbw, ubw = (self._args[i] for i in (0, 2, 3, 4, 5))
        self._lin_eval()
        nw = self.nw
        np.subtract(ubw, w, out=self._bu[:nw])
        np.subtract(lbw, w, out=self._bl[:nw])
        np.subtract(ubg, self._g, out=self._bu[nw:])
        np.subtract(lbg, self._g, out=self._bl[nw:])
        # DAQP's infinity is a finite 1e30: inf − inf in its bound updates gave NaN steps.
        # (the ufuncs, not np.clip: the same values, without its ~5 µs of Python per call)
        np.minimum(self._bu, _DAQP_INF, out=self._bu)
        np.maximum(self._bl, -_DAQP_INF, out=self._bl)
        if self._daqp_warm:  # the previous QP's active set is DAQP's start
            # H is not passed: the Gauss-Newton Hessian of a cost quadratic in w is constant
            # (2 JᵣᵀJᵣ + regularisation), and DAQP refactors what it is given (measured: an
            # update with H costs as much as the solve)
            flag = self._daqp.update(f=self._grad, A=self._a, bupper=self._bu, blower=self._bl)
        else:
            self._sense[nw:] = np.where(lbg == ubg, 5, 0)  # equality rows
            flag, _ = self._daqp.setup(
                self._h, self._grad, self._a, self._bu, self._bl, self._sense
            )
        if flag < 0:
            self._daqp_warm = False
            return False
        dw, _, exitflag, _ = self._daqp.solve()
        if exitflag < 1 or not np.isfinite(dw).all():
            self._daqp_warm = False
            return False
        self._daqp_warm = True
        np.add(w, dw, out=self._w_out)
        self._pred_eval()
        return True

    def reset(self) -> None:
        """Forget the QP solver's warm-start memory (called at every departure).

        qpOASES hot-starts each QP from the previous call's active set and factorisation.
        Each vehicle has its own LMPC (controllers/dm0.py), but that memory would still make a
        traversal's numbers depend on what the vehicle solved before it (its previous edge,
        or nothing after a resume rebuilt the engine). A fresh QP Function per traversal
        (~1 ms) makes a traversal a function of its own inputs: same seed, same numbers,
        resumed or not.
        """
        if self.settings.backend == "rti":
            self._build_step()
            self._daqp_warm = False

    def _qp_options(self) -> dict[str, Any]:
        s = self.settings
        if self._conic_solver == "qpoases":
            # the Gauss-Newton Hessian is positive definite (regularised), so qpOASES's
            # zero-curvature tests never fire: skipping them saves ~10 % of the QP, same iterates
            return {"printLevel": "none", "enableNZCTests": False, "error_on_fail": False}
        if s.qp_solver == "osqp":
            return {
                "osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6, "polish": True},
                "error_on_fail": False,
            }
        return {"error_on_fail": False}

    def bounds(self, v_max: float) -> tuple[np.ndarray, ...]:
        """(lbg, ubg, lbw, ubw) for an edge with speed limit v_max (eq. CTcons)."""
        s, n, k = self.settings, self.n, self.k
        lbg = np.concatenate([np.tile([-np.pi, 0.0, 0.0], n), np.zeros(6)])
        ubg = np.concatenate([np.tile([np.pi, v_max, 100.0], n), np.zeros(6)])
        ubg[3 * n + 4] = np.inf
        umax = np.tile([s.a_max, s.delta_max], n)
        lbw = np.concatenate([-umax, np.zeros(k), np.full(2, -np.inf), [0.0]])
        ubw = np.concatenate([umax, np.full(k, np.inf), np.full(2, np.inf), [np.inf]])
        return lbg, ubg, lbw, ubw

    @staticmethod
    def params(
        x0: np.ndarray, alpha: float, ss: np.ndarray, val: np.ndarray, length: float
    ) -> np.ndarray:
        return np.concatenate([x0, [alpha], ss.ravel(order="F"), val, [length]])

    def fill_params(
        self, x0: np.ndarray, alpha: float, ss: np.ndarray, val: np.ndarray, length: float
    ) -> np.ndarray:
        """:meth:`params` written into the one array the solver reads (the control step's
        path: no new arrays); valid until the next call."""
        p, k = self._p, self.k
        p[:NX] = x0
        p[NX] = alpha
        p[NX + 1 : NX + 1 + NX * k].reshape(NX, k)[...] = ss.T  # column-major, as params
        p[NX + 1 + NX * k : NX + 1 + (NX + 1) * k] = val
        p[-1] = length
        return p

    def _rti_iteration(self) -> str | None:
        """One SQP iteration from the arguments in ``_args`` into ``_w_out``/``_x_out``;
        returns None, or the QP solver's status if it failed."""
        if self._buf is not None:
            self._eval()
            ret = self._buf.ret()
            return None if ret == 0 else f"QP failed (unified return status {ret})"
        w_dm, x_dm = self._step(*self._args)
        stats = self._step.stats()
        if not stats["success"]:
            return str(stats.get("return_status", "unknown"))
        self._w_out[:] = np.asarray(w_dm).ravel()
        self._x_out[:] = np.asarray(x_dm).ravel(order="F")
        return None

    def _iterate(self) -> str | None:
        """One SQP iteration (``_rti_iteration``), silencing qpOASES's banner at a fresh
        solver's first call; on DAQP first if it is the QP solver."""
        if self._daqp is not None:
            if self._daqp_iteration():
                return None
            self.qp_fallbacks += 1
        if not self._fresh:
            return self._rti_iteration()
        with _quiet():
            failure = self._rti_iteration()
        self._fresh = False
        return failure

    def solve(
        self, w0: np.ndarray, p: np.ndarray, bounds: tuple[np.ndarray, ...], iterations: int
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Returns (w, predicted states (N+1, 5), success). Never raises on solver failure."""
        try:
            if self.settings.backend == "rti":
                a_w, a_p = self._args[0], self._args[1]
                if p is not a_p:  # fill_params wrote it there already
                    a_p[:] = p
                if bounds is not self._bounds_in_args:  # the same tuple all along an edge
                    for dst, src in zip(self._args[2:], bounds, strict=True):
                        dst[:] = src
                    self._bounds_in_args = bounds
                w = w0
                for _ in range(iterations):
                    a_w[:] = w
                    failure = self._iterate()
                    if failure is not None and self._conic_solver == "qpoases":
                        # A hot start can fail where the QP itself is fine: on short edges
                        # left at rest with a sharp turn, the working set carried over broke
                        # qpOASES's TQ factorisation ("abnormal termination", measured). The
                        # same QP cold, on a fresh solver (the failure poisoned the old one's
                        # memory anyway), solved every such case seen; a failure of the
                        # cold solve is the QP's own.
                        self._build_step()
                        self.cold_retries += 1
                        failure = self._iterate()
                    if failure is not None:
                        self.last_failure = failure
                        if self._conic_solver == "qpoases":
                            self._build_step()
                        return w0, np.empty((0, NX)), False
                    w = self._w_out.copy()
                x = self._x_out.reshape(NX, self.n + 1).T.copy()
            else:
                lbg, ubg, lbw, ubw = bounds
                out = self._nlp(x0=w0, p=p, lbg=lbg, ubg=ubg, lbx=lbw, ubx=ubw)
                raise_if_interrupted(self._nlp.stats())
                if not self._nlp.stats()["success"]:
                    return w0, np.empty((0, NX)), False
                w = np.asarray(out["x"]).ravel()
                x = np.asarray(self.predict(w, p))
        except RuntimeError:
            return w0, np.empty((0, NX)), False
        ok = bool(np.isfinite(w).all() and np.isfinite(x).all())
        # the RTI step linearises the terminal constraint; accept only near-feasible iterates
        ok = ok and x[-1, V] >= -1e-3
        return w, x, ok
