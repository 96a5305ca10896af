from pathlib import Path

import numpy as np
import pytest

from controllers.dm0 import DecisionMaker0
from controllers.dynamics import Constraints
from controllers.lmpc import LMPC
from controllers.settings import Level0Settings
from sim.plant import Plant

QPOASES = Level0Settings(qp_solver="qpoases")  # the fused call's own behaviour


@pytest.mark.parametrize(
    ("length", "v_max", "alpha_hat", "alpha", "soc0", "soc_ref"),
    [
        # seed 0, P_E 0.5, day 16, edge 7→6: SOC_ref is 0.6 % inside reach under α̂, out of
        # reach under α; the hard SOC row stopped the vehicle 11-16 m short (no fallback)
        (47.76, 3.178, 0.337, 0.358, 92.587, 75.892),
        # the same overtaking on a fast edge: the QP became infeasible at the end, and the
        # batch fallback held the vehicle at rest 0.33 m past the node
        (40.0, 8.0, 0.30, 0.33, 90.0, 77.5),
    ],
)
def test_soc_ref_lost_to_alpha_above_estimate_still_arrives(
    length: float, v_max: float, alpha_hat: float, alpha: float, soc0: float, soc_ref: float
) -> None:
    dm = DecisionMaker0()
    x = np.array([0.0, 0.0, 0.0, 0.0, soc0])
    plan = dm.begin_edge("e", x, (length, 0.0), soc_ref, None, v_max, alpha_hat)
    assert not plan.soc_violated  # reachable under α̂: the deficit only shows on the way
    plant = Plant(alpha, Constraints(v_max))
    for _ in range(3 * plan.steps):
        if dm.is_arrived(x):
            break
        u, _ = dm.step(x)
        x = plant.step(x, u)
    assert dm.is_arrived(x), f"at rest {np.hypot(x[0] - length, x[1]):.2f} m from the node"
    assert dm._k <= plan.steps + 5  # no dawdling: as fast as the batch plan
    assert dm.counters.total == 0
    # the smallest deficit the plant allows: the straight line at the true α
    assert x[4] == pytest.approx(soc0 - alpha * length, abs=0.05)
    assert x[4] < soc_ref


def _edge_problem(dm: DecisionMaker0) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """(w0, p, bounds) of the first LMPC step of a 30 m edge."""
    x = np.array([0.0, 0.0, 0.3, 0.0, 90.0])
    dm.begin_edge("e", x, (30.0, 0.0), 20.0, None, 6.0, 0.3)
    pts, val, _ = dm._ss.local(dm._query, dm.settings.ss_points, np.ones(4))
    p = dm.lmpc.params(dm._frame.to_edge(x), 0.3, pts, val, dm._frame.length)
    return dm._w.copy(), p, dm._bounds


def test_buffer_evaluation_equals_a_plain_function_call() -> None:
    dm = DecisionMaker0(QPOASES)
    w0, p, bounds = _edge_problem(dm)
    lm = dm.lmpc
    lm.reset()
    w, x, ok = lm.solve(w0, p, bounds, 3)
    assert ok
    lm.reset()  # the same fresh qpOASES state for the reference
    wr = w0
    for _ in range(3):
        wr_dm, xr_dm = lm._step(wr, p, *bounds)
        wr = np.asarray(wr_dm).ravel()
    assert np.array_equal(w, wr)
    assert np.array_equal(x, np.asarray(xr_dm))


@pytest.mark.parametrize("qp_solver", ["qpoases", "osqp"])  # buffer, plain call
def test_failed_qp_is_reported_and_the_solver_rebuilt(qp_solver: str) -> None:
    dm = DecisionMaker0(Level0Settings(qp_solver=qp_solver))
    w0, p, bounds = _edge_problem(dm)
    lm = dm.lmpc
    lbg, ubg, lbw, ubw = (b.copy() for b in bounds)
    lbg[-1] = ubg[-1] = 5.0  # Σλ = 5 with λ <= 0.01: infeasible
    ubw[2 * lm.n : 2 * lm.n + lm.k] = 0.01
    before = lm.rebuilds
    w, x, ok = lm.solve(w0, p, (lbg, ubg, lbw, ubw), 1)
    assert not ok and np.array_equal(w, w0) and x.shape == (0, 5)
    # qpOASES: rebuilt for the cold retry and again after it failed too (poisoned memory)
    assert lm.rebuilds == before + 2 * (qp_solver == "qpoases")
    assert lm.cold_retries == (qp_solver == "qpoases")
    assert lm.solve(w0, p, bounds, 1)[2]  # the rebuilt solver works again


def test_a_failed_hot_start_is_solved_again_cold() -> None:
    """The first control step of edge 6→5 (small preset, seed 0, day 2, vehicle 1, batch on
    fatrop): 2.5 s long, left at rest 1.66 rad off its heading. In the third of the eight SQP
    iterations qpOASES's hot start ended in "abnormal termination due to TQ factorisation"
    and the step fell back to the shifted plan; the same QP cold, on a fresh solver, solves."""
    data = np.load(Path(__file__).parent.parent / "data" / "lmpc_hot_start_failure.npz")
    w0, p = data["w0"], data["p"]
    bounds = tuple(data[k] for k in ("lbg", "ubg", "lbw", "ubw"))
    lm = LMPC(QPOASES)
    # the case still is one: hot-started iterations alone fail (no retry)
    lm._args[1][:] = p
    for dst, src in zip(lm._args[2:], bounds, strict=True):
        dst[:] = src
    w, failures = w0, []
    for _ in range(8):
        lm._args[0][:] = w
        failures.append(lm._iterate())
        if failures[-1] is not None:
            break
        w = lm._w_out.copy()
    assert failures[-1] is not None and len(failures) < 8
    fresh = LMPC(QPOASES)
    w, x, ok = fresh.solve(w0, p, bounds, 8)
    assert ok and fresh.cold_retries == 1
    assert np.all(np.isfinite(w)) and x.shape == (fresh.n + 1, 5)
    # the plan it returns is a real one: it turns towards the node and speeds up
    assert x[-1, 3] > 1.0 and abs(x[-1, 2]) < abs(x[0, 2])


def test_fill_params_writes_what_params_builds() -> None:
    """The control step's in-place parameter vector is eq. (lmpc)'s p, element for element."""
    lm = LMPC()
    rng = np.random.default_rng(4)
    for _ in range(3):
        x0, ss, val = rng.normal(size=5), rng.normal(size=(lm.k, 5)), rng.random(lm.k)
        want = LMPC.params(x0, 0.31, ss, val, 42.0)
        assert np.array_equal(lm.fill_params(x0, 0.31, ss, val, 42.0), want)


def test_daqp_solves_the_qps_qpoases_solves() -> None:
    """qp_solver "daqp": the same SQP iterations, the QP on DAQP, hot-started along the edge
    from the previous QP's active set; the solution is qpOASES's within the QP tolerance."""
    ref, dq = DecisionMaker0(QPOASES), DecisionMaker0(Level0Settings(qp_solver="daqp"))
    w0, p, bounds = _edge_problem(ref)
    _edge_problem(dq)
    for iterations in (8, 1, 1):  # a cold first step, then hot-started ones
        wr, xr, okr = ref.lmpc.solve(w0, p, bounds, iterations)
        wd, xd, okd = dq.lmpc.solve(w0, p, bounds, iterations)
        assert okr and okd
        np.testing.assert_allclose(wd, wr, atol=1e-6)
        np.testing.assert_allclose(xd, xr, atol=1e-6)
        w0 = wr
    assert dq.lmpc.qp_fallbacks == 0 and dq.lmpc._daqp_warm


def test_a_qp_daqp_fails_is_solved_on_qpoases_and_counted(monkeypatch) -> None:
    ref, dq = DecisionMaker0(QPOASES), DecisionMaker0(Level0Settings(qp_solver="daqp"))
    w0, p, bounds = _edge_problem(ref)
    _edge_problem(dq)

    class Failing:  # DAQP's workspace, its every solve reported failed (exitflag -1)
        def __init__(self, model: object) -> None:
            self.setup, self.update = model.setup, model.update  # type: ignore[attr-defined]

        def solve(self) -> tuple:
            return np.zeros(dq.lmpc.nw), 0.0, -1, {}

    monkeypatch.setattr(dq.lmpc, "_daqp", Failing(dq.lmpc._daqp))
    wr, xr, _ = ref.lmpc.solve(w0, p, bounds, 3)
    wd, xd, ok = dq.lmpc.solve(w0, p, bounds, 3)
    assert ok and dq.lmpc.qp_fallbacks == 3 and not dq.lmpc._daqp_warm
    # qpOASES's own answer, bit for bit: the fused call on the same arguments
    assert np.array_equal(wd, wr) and np.array_equal(xd, xr)


def test_daqp_drives_an_edge_like_qpoases() -> None:
    ends = {}
    for qp in ("qpoases", "daqp"):
        dm = DecisionMaker0(Level0Settings(qp_solver=qp))
        x = np.array([0.0, 0.0, 0.8, 0.0, 90.0])
        plan = dm.begin_edge("e", x, (40.0, 0.0), 50.0, None, 8.0, 0.3)
        plant = Plant(0.3, Constraints(8.0))
        for _ in range(3 * plan.steps):
            if dm.is_arrived(x):
                break
            u, _ = dm.step(x)
            x = plant.step(x, u)
        assert dm.is_arrived(x) and dm.counters.total == 0
        ends[qp] = (dm._k, x[4])
    assert abs(ends["daqp"][0] - ends["qpoases"][0]) <= 1  # steps to the node
    assert ends["daqp"][1] == pytest.approx(ends["qpoases"][1], abs=0.01)
