"""The LMPC's QPs on other QP solvers: recorded from a paper day, replayed (issue 19).

Run: .venv/bin/python -m bench.bench_qp [DAYS]   (writes section `qp` of docs/benchmarks.md)

Records every LMPC solve of DAYS days of the `paper` preset (its start w, parameters, edge
speed limit, SQP iterations, the result, and the departures at which the LMPC is reset), then
replays the sequence on each back end and compares the result with the recorded qpOASES one:

- qpOASES (``qp_solver = "qpoases"``, the recording's): the fused linearisation + QP call
  through its buffer (the replay should give back the recorded numbers);
- DAQP (a dual active-set solver for dense QPs) on the same condensed QP, the LMPC's
  ``qp_solver = "daqp"``, the default: the linearisation one CasADi call into preallocated
  arrays, DAQP's workspace hot-started from the previous QP's active set along an edge,
  qpOASES on the fused call for a QP DAQP fails (counted); run alternately with qpOASES,
  twice each, the lower CPU of each kept (a shared machine);
- HPIPM (a Riccati interior-point solver) on the same QP lifted stage by stage: the states
  kept as variables with the Euler dynamics as equality rows, λ, σ, ε as inputs of the last
  stage carried into the terminal state. Linearised at the simulated states of w (zero
  gaps), its solution is the condensed QP's, so only the QP solver differs. It is called
  directly, not fused: CasADi 3.8.2's HPIPM interface segfaults inside an MX Function.

CPU time per LMPC solve (one control step; the first step of an edge takes 8 iterations).
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from bench._report import machine_line, write_section
from controllers.dynamics import NU, NX, SOC, euler_step
from controllers.lmpc import LMPC, _quiet
from controllers.settings import Level0Settings
from sim.engine import run
from sim.presets import preset

INF = 1e8  # HPIPM bounds every variable; CasADi's interface maps ±inf to ±1e8 as well


@dataclass
class Solve:
    w0: np.ndarray
    p: np.ndarray
    v_max: float
    iterations: int
    w: np.ndarray
    ok: bool
    vehicle: int  # which LMPC (each vehicle has its own, with its own qpOASES memory)


def record(days: int) -> list[Solve | int]:
    """The LMPC solves of a paper run in order; an int marks that vehicle's reset (a
    departure)."""
    seq: list[Solve | int] = []
    solve, reset = LMPC.solve, LMPC.reset
    ids: dict[int, int] = {}

    def recording_solve(self: LMPC, w0, p, bounds, iterations):  # type: ignore[no-untyped-def]
        w, x, ok = solve(self, w0, p, bounds, iterations)
        v = ids.setdefault(id(self), len(ids))
        seq.append(Solve(w0.copy(), p.copy(), float(bounds[1][1]), iterations, w.copy(), ok, v))
        return w, x, ok

    def recording_reset(self: LMPC) -> None:
        seq.append(ids.setdefault(id(self), len(ids)))
        reset(self)

    LMPC.solve, LMPC.reset = recording_solve, recording_reset  # type: ignore[method-assign]
    try:
        cfg = preset("paper")
        qpoases = {**cfg.level0.model_dump(), "qp_solver": "qpoases"}  # the reference answers
        run(cfg.with_overrides(days=days, level0=qpoases))
    finally:
        LMPC.solve, LMPC.reset = solve, reset  # type: ignore[method-assign]
    return seq


def replay_lmpc(
    seq: list[Solve | int], settings: Level0Settings, fallbacks: list[int] | None = None
) -> tuple[list, float]:
    """Replay on controllers.lmpc.LMPC (its QP solver from ``settings``), one per vehicle as
    in the engine: results, CPU s; the QPs DAQP failed appended to ``fallbacks``."""
    lmpcs: dict[int, LMPC] = {}
    out, cpu = [], 0.0
    for r in seq:
        if isinstance(r, int):
            if r in lmpcs:
                lmpcs[r].reset()
            continue
        lm = lmpcs.get(r.vehicle) or lmpcs.setdefault(r.vehicle, LMPC(settings))
        bounds = lm.bounds(r.v_max)
        t0 = time.process_time()
        w, _, ok = lm.solve(r.w0, r.p, bounds, r.iterations)
        cpu += time.process_time() - t0
        out.append((w, ok, None))
    if fallbacks is not None:
        fallbacks.append(sum(lm.qp_fallbacks for lm in lmpcs.values()))
    return out, cpu


class LiftedQP:
    """The LMPC's Gauss-Newton QP stage by stage for HPIPM (see the module docstring)."""

    def __init__(self, s: Level0Settings) -> None:
        n, k = s.horizon, s.ss_size
        nt = k + 3  # λ, σ, ε
        self.k, self.nt = k, nt
        u, lam = ca.SX.sym("u", NU, n), ca.SX.sym("lam", k)
        sigma, eps = ca.SX.sym("sigma", 2), ca.SX.sym("eps")
        x0, alpha = ca.SX.sym("x0", NX), ca.SX.sym("alpha")
        ss, val, length = ca.SX.sym("S", k, NX), ca.SX.sym("V", k), ca.SX.sym("L")
        w, p = ca.veccat(u, lam, sigma, eps), ca.veccat(x0, alpha, ss, val, length)
        us = [ca.SX.sym(f"u{t}", NU) for t in range(n)]
        xs = [ca.SX.sym(f"x{t}", NX) for t in range(n + 1)]
        tail, tail_n = ca.SX.sym("t", nt), ca.SX.sym("tN", nt)  # λσε, and its copy at stage N
        layout: list[tuple[ca.SX, str]] = []  # HPIPM's order: [x_k, u_k] stage by stage
        for t in range(n):
            layout += [(xs[t], "x0" if t == 0 else "x"), (us[t], "u")]
        layout += [(tail, "t"), (xs[n], "x"), (tail_n, "tN")]  # λσε: inputs of stage N-1
        parts = [v for v, _ in layout]
        kinds = [kind for v, kind in layout for _ in range(v.numel())]
        big_w = ca.vertcat(*parts)
        self.kinds = np.array(kinds)
        gaps = []
        for t in range(n):
            f = euler_step(xs[t], us[t], alpha, s.dt)
            if t == n - 1:
                gaps.append(ca.vertcat(f, tail) - ca.vertcat(xs[n], tail_n))
            else:
                gaps.append(f - xs[t + 1])
        lam_n, sig_n, eps_n = tail_n[:k], tail_n[k : k + 2], tail_n[k + 2]
        xn = xs[n]
        terminal = ca.vertcat(
            xn[:2] - ss[:, :2].T @ lam_n - sig_n,
            xn[2:4] - ss[:, 2:4].T @ lam_n,
            xn[SOC] + eps_n - ss[:, SOC].T @ lam_n,
            ca.sum1(lam_n) - 1.0,
        )
        g = ca.vertcat(*gaps, terminal)
        uu = ca.horzcat(*us)
        resid = ca.veccat(
            np.sqrt(s.accel_weight) * uu[0, :],
            np.sqrt(s.steer_weight) * uu[1, :],
            np.sqrt(s.terminal_slack_weight) * tail[k : k + 2],
        )
        f_cost = (
            val.T @ tail[:k]
            + s.goal_weight * sum(length - xs[t][0] for t in range(1, n + 1))
            + ca.sumsqr(resid)
            + s.soc_slack_weight * tail[k + 2]
        )
        jr = ca.jacobian(resid, big_w)
        reg = ca.DM(np.isin(self.kinds, ("u", "t")).astype(float))  # the condensed QP's w
        hess = 2.0 * jr.T @ jr + s.hessian_regularisation * ca.diag(reg)
        jac = ca.jacobian(g, big_w)
        lin = ca.Function("lin", [big_w, p], [g, jac, ca.gradient(f_cost, big_w), hess])
        sim = [x0]
        for t in range(n):
            sim.append(euler_step(sim[-1], u[:, t], alpha, s.dt))
        tv = ca.vertcat(lam, sigma, eps)
        values = {"x0": [sim[0]], "x": sim[1:], "u": [u[:, t] for t in range(n)], "t": [tv]}
        values["tN"] = [tv]
        taken = {kind: iter(vs) for kind, vs in values.items()}
        at = ca.vertcat(*[next(taken[kind]) for _, kind in layout])  # w at the simulated states
        self.lin = ca.Function("lin_at_w", [w, p], [*lin(at, p), at])
        self.n_rows, self.n_vars = g.numel(), big_w.numel()
        dims = {
            "N": n,
            "nx": [NX] * n + [NX + nt],
            "nu": [NU] * (n - 1) + [NU + nt, 0],
            "ng": [0] * n + [6],
        }
        sparsity = {"h": hess.sparsity(), "a": jac.sparsity()}
        with _quiet():  # the interface prints its dimensions
            self.qp = ca.conic("lmpc_lifted", "hpipm", sparsity, {"error_on_fail": False, **dims})
        self.w_index = np.concatenate(
            [np.flatnonzero(self.kinds == "u"), np.flatnonzero(self.kinds == "t")]
        )
        self.relative = (self.kinds != "x0").astype(float)  # x0 is fixed: its step is 0

    def bounds(self, s: Level0Settings, v_max: float) -> tuple[np.ndarray, ...]:
        k = self.k
        box = {
            "x0": (np.zeros(NX), np.zeros(NX)),
            "x": ([-INF, -INF, -np.pi, 0.0, 0.0], [INF, INF, np.pi, v_max, 100.0]),
            "u": ([-s.a_max, -s.delta_max], [s.a_max, s.delta_max]),
            "t": ([0.0] * k + [-INF, -INF, 0.0], [INF] * self.nt),
            "tN": ([-INF] * self.nt, [INF] * self.nt),
        }
        lb, ub = np.empty(self.n_vars), np.empty(self.n_vars)
        for kind, (lo, hi) in box.items():
            idx = np.flatnonzero(self.kinds == kind)
            lb[idx] = np.tile(lo, idx.size // len(lo))
            ub[idx] = np.tile(hi, idx.size // len(hi))
        lbg, ubg = np.zeros(self.n_rows), np.zeros(self.n_rows)
        ubg[-2] = INF  # the SOC row is an inequality
        return lbg, ubg, lb, ub

    def step(self, w: np.ndarray, p: np.ndarray, b: tuple[np.ndarray, ...]) -> np.ndarray | None:
        g, jac, grad, hess, at = self.lin(w, p)
        g, at = np.asarray(g).ravel(), np.asarray(at).ravel()
        lbg, ubg, lb, ub = b
        lbx = np.clip(lb - at * self.relative, -INF, INF)
        ubx = np.clip(ub - at * self.relative, -INF, INF)
        with _quiet():
            sol = self.qp(h=hess, g=grad, a=jac, lba=lbg - g, uba=ubg - g, lbx=lbx, ubx=ubx)
        if not self.qp.stats()["success"]:
            return None
        return w + np.asarray(sol["x"]).ravel()[self.w_index]


def replay_hpipm(seq: list[Solve | int], s: Level0Settings) -> tuple[list, float]:
    qp = LiftedQP(s)  # an interior-point solver keeps nothing between calls: one serves all
    out, cpu = [], 0.0
    for r in seq:
        if isinstance(r, int):
            continue
        b = qp.bounds(s, r.v_max)
        t0 = time.process_time()
        w: np.ndarray | None = r.w0
        iters = []
        for _ in range(r.iterations):
            assert w is not None
            w = qp.step(w, r.p, b)
            iters.append(int(qp.qp.stats()["iter_count"]))
            if w is None:
                break
        cpu += time.process_time() - t0
        out.append((r.w0 if w is None else w, w is not None, iters))
    return out, cpu


def main(days: int = 1) -> None:
    s = Level0Settings(qp_solver="qpoases")
    seq = record(days)
    solves = [r for r in seq if not isinstance(r, int)]
    print(f"recorded {len(solves)} LMPC solves over {days} paper day(s)", flush=True)
    daqp = Level0Settings(qp_solver="daqp")
    fallbacks: list[int] = []
    # alternately, twice each: the lower CPU of each (other jobs share the machine)
    runs = {"qpOASES (qp_solver 'qpoases', fused buffer call)": [], "DAQP (the default)": []}
    for _ in range(2):
        runs["qpOASES (qp_solver 'qpoases', fused buffer call)"].append(replay_lmpc(seq, s))
        runs["DAQP (the default)"].append(replay_lmpc(seq, daqp, fallbacks))
    best = {name: min(r, key=lambda oc: oc[1]) for name, r in runs.items()}
    backends = {
        **{name: (lambda oc=oc: oc) for name, oc in best.items()},
        "HPIPM, lifted QP (direct call)": lambda: replay_hpipm(seq, s),
    }
    rows = []
    for name, replay in backends.items():
        out, cpu = replay()
        failed = sum(not ok for _, ok, _ in out)
        both = [(w, r.w) for (w, ok, _), r in zip(out, solves, strict=True) if ok and r.ok]
        dev = np.array([np.max(np.abs(a - b)) for a, b in both])
        its = [i for *_, it in out if it for i in it]
        fell = str(fallbacks[0]) if name.startswith("DAQP") else "—"
        row = (
            f"| {name} | {len(out)} | {failed} | {fell} | {np.median(dev):.1e} / "
            f"{np.percentile(dev, 99):.1e} / {dev.max():.1e} | {1e6 * cpu / len(out):.0f} | "
            f"{int(np.median(its)) if its else '—'} |"
        )
        rows.append(row)
        print(row, flush=True)
    lines = [
        "## The LMPC's QP on other solvers (bench/bench_qp.py)",
        "",
        machine_line(),
        "",
        f"The LMPC solves of {days} `paper` day(s) ({len(solves)} control steps, P_E 0.95), "
        'recorded on qpOASES (`qp_solver = "qpoases"`) and replayed in order on each back '
        "end, one LMPC per vehicle (the departures' resets included). Largest Δw = the "
        "largest difference of the solution from the recorded one (inputs, λ, σ, ε), over "
        "the steps both solved; CPU per control step "
        "(the first step of an edge takes 8 SQP iterations, the others 1). HPIPM takes the "
        "QP lifted stage by stage (module docstring) and is called directly: inside the fused "
        "MX Function CasADi 3.8.2's interface segfaults. DAQP through CasADi's own conic "
        "plugin inside the fused call (no hot start) took 326 µs a step with 169 failures "
        "(2026-12-21, this section then). 1-minute load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores.",
        "",
        "| QP solver | steps | failed | QPs on qpOASES after DAQP failed "
        "| largest Δw: median / p99 / max | CPU per step [µs] | solver iterations (median) |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_qp {days}`.",
    ]
    write_section("qp", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1)
