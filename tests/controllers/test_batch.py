import os
import signal
import threading
import time

import casadi as ca
import numpy as np
import pytest

from controllers.batch import BatchOCP, analytic_min_time
from controllers.settings import Level0Settings


@pytest.mark.parametrize(("length", "v_max"), [(50.0, 8.0), (80.0, 4.0)])
def test_batch_time_matches_bang_bang(length: float, v_max: float) -> None:
    r = BatchOCP().solve(np.array([0, 0, 0, 0, 100.0]), length, v_max, 0.5, 10.0)
    t_min = analytic_min_time(length, v_max, 5.0)
    assert not r["solver_failed"]
    assert r["time_continuous"] == pytest.approx(t_min, rel=0.02)
    steps = r["states"].shape[0] - 1
    assert steps * 0.1 == pytest.approx(t_min, rel=0.02)
    end = r["states"][-1]
    assert np.hypot(end[0] - length, end[1]) <= 0.2 and end[3] <= 0.05
    assert end[4] >= 10.0


def test_deadline_violation_is_flagged_not_failed() -> None:
    r = BatchOCP().solve(np.array([0, 0, 0, 0, 100.0]), 50.0, 8.0, 0.5, 10.0, time_budget=5.0)
    assert r["deadline_violated"] and not r["solver_failed"]
    assert r["time_continuous"] > 5.0


def test_unreachable_soc_ref_is_flagged_and_still_planned() -> None:
    # 0.5 × 50 m = 25 SOC units: from 60 the node is reached with 35 < SOC_ref 40
    r = BatchOCP().solve(np.array([0, 0, 0, 0, 60.0]), 50.0, 8.0, 0.5, 40.0)
    assert r["soc_violated"] and not r["solver_failed"]
    assert r["states"][-1, 4] == pytest.approx(35.0, abs=0.1)


@pytest.mark.parametrize(("soc0", "alpha", "soc_ref"), [(60.0, 0.5, 40.0), (80.0, 0.3, 79.0)])
def test_soc_out_of_reach_skips_the_failing_solve_with_the_same_plan(
    soc0: float, alpha: float, soc_ref: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    x0 = np.array([0.1, -0.05, 0.4, 0.0, soc0])
    b = BatchOCP()
    assert b.soc_out_of_reach(x0, 50.0, alpha, soc_ref)
    fast = b.solve(x0, 50.0, 8.0, alpha, soc_ref)
    monkeypatch.setattr(BatchOCP, "soc_out_of_reach", lambda *_: False)
    slow = b.solve(x0, 50.0, 8.0, alpha, soc_ref)  # fails with the row first, then without
    assert fast["soc_violated"] and slow["soc_violated"] and not fast["solver_failed"]
    assert fast["soc_relaxed"] and slow["soc_relaxed"]  # both planned without the SOC row
    for k in ("states", "inputs"):
        assert np.array_equal(fast[k], slow[k])
    assert fast["time_continuous"] == slow["time_continuous"]


def test_soc_within_reach_is_not_prejudged() -> None:
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 60.0])
    b = BatchOCP()
    # 0.5 × 50 m = 25: SOC_ref 35 is just reachable, 35.04 is within the margin of tolerance
    assert not b.soc_out_of_reach(x0, 50.0, 0.5, 35.0)
    assert not b.soc_out_of_reach(x0, 50.0, 0.5, 35.04)
    assert b.soc_out_of_reach(x0, 50.0, 0.5, 35.1)


@pytest.mark.parametrize("theta0", [0.0, 1.5])
def test_a_plan_that_meets_soc_ref_is_not_flagged(theta0: float) -> None:
    """SOC_ref at exactly what the free minimum-time plan leaves: the solve with the row may
    fail on round-off and the free retry is delivered, but it meets SOC_ref (up to the
    dt-grid resampling), so it is no violation."""
    b = BatchOCP()
    x0 = np.array([0.0, 0.0, theta0, 0.0, 100.0])
    free = b.solve(x0, 37.3, 8.0, 0.3, 0.0)
    r = b.solve(x0, 37.3, 8.0, 0.3, float(free["states"][-1, 4]))
    assert not r["solver_failed"] and not r["soc_violated"]
    assert r["states"][-1, 4] >= free["states"][-1, 4] - 0.3 * 0.02


def test_a_plan_solved_with_its_soc_row_is_not_relaxed() -> None:
    r = BatchOCP().solve(np.array([0, 0, 0, 0, 100.0]), 50.0, 8.0, 0.5, 10.0)
    assert not r["soc_relaxed"] and not r["soc_violated"]


def test_a_failed_soc_solve_is_retried_without_the_row_and_says_so() -> None:
    # 0.5 × 50 m = 25 from 60: SOC_ref 35.03 is not provably out of reach (within IPOPT's
    # tolerance margin), so the solve with the row runs, finds it infeasible, and the plan
    # is the retry's without it
    b = BatchOCP()
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 60.0])
    assert not b.soc_out_of_reach(x0, 50.0, 0.5, 35.03)
    r = b.solve(x0, 50.0, 8.0, 0.5, 35.03)
    assert r["soc_relaxed"] and not r["solver_failed"]


def test_a_failed_solve_of_a_long_slow_edge_still_plans_onto_the_node() -> None:
    # α̂ 0.5 × 240 m = 120 % of charge: infeasible even without SOC_ref (SOC >= 0), so the
    # plan is the guess; on the OCP's 2.4 s intervals it used to end 1.1 m off the node
    r = BatchOCP().solve(np.array([0, 0, 0, 0, 100.0]), 240.0, 0.5, 0.5, 0.0)
    assert r["solver_failed"]
    end = r["states"][-1]
    assert np.hypot(end[0] - 240.0, end[1]) <= 0.05 and end[3] == 0.0
    assert r["states"].shape[0] - 1 == pytest.approx(10 * analytic_min_time(240, 0.5, 5.0), abs=2)


_TURNING_START = np.array([0.0, 0.0, 2.5, 0.0, 100.0])


def _seconds_until_ctrl_c_stops(b: BatchOCP, after: float) -> float:
    """Send SIGINT ``after`` s into a batch solve of a turning start; assert it raises
    KeyboardInterrupt and return how long the solve ran."""
    x0 = _TURNING_START
    b._solver(b.intervals_for(b._guess(x0, 60.0, 6.0, 2)[0]))  # build it before the clock
    timer = threading.Timer(after, os.kill, (os.getpid(), signal.SIGINT))
    # Python leaves SIGINT ignored when it started ignored (a job a non-interactive shell put
    # in the background, as CI may run the suite): give it Python's Ctrl-C for this test
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            b.solve(x0, 60.0, 6.0, 0.3, 50.0)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, before)
    return time.perf_counter() - t0


def test_ctrl_c_during_an_ipopt_solve_interrupts_it() -> None:
    # An unreachable tolerance keeps IPOPT iterating for seconds: the SIGINT lands inside the
    # solve, where CasADi swallowed it (a warning, a "failed" solve, a retry without the SOC
    # row) instead of stopping the program.
    slow = {"print_level": 0, "tol": 1e-30, "max_iter": 3000, "acceptable_iter": 0}
    b = BatchOCP(Level0Settings(batch_solver="ipopt", ipopt_options=slow))
    assert _seconds_until_ctrl_c_stops(b, 0.5) < 3.0  # the first solve alone runs ~4 s


def test_ctrl_c_during_a_fatrop_solve_interrupts_it(monkeypatch: pytest.MonkeyPatch) -> None:
    # fatrop prints the KeyboardInterrupt raised inside its solve and carries on, so a
    # Ctrl-C was lost. An unreachable tolerance, with fatrop's "acceptable" exit switched off,
    # keeps this solve iterating for ~25 s.
    nlpsol = ca.nlpsol

    def never_acceptable(name: str, plugin: str, nlp: dict, opts: dict) -> ca.Function:
        if plugin == "fatrop":
            opts = {**opts, "fatrop.acceptable_iter": 100_000}
        return nlpsol(name, plugin, nlp, opts)

    monkeypatch.setattr(ca, "nlpsol", never_acceptable)
    slow = {"print_level": 0, "tol": 1e-30, "max_iter": 20_000}
    b = BatchOCP(Level0Settings(batch_solver="fatrop", ipopt_options=slow))
    # raised when the interrupted solve returned, not after it and its retry
    assert _seconds_until_ctrl_c_stops(b, 0.3) < 10.0


@pytest.mark.parametrize(
    ("x0", "length", "v_max", "alpha", "soc_ref"),
    [
        ([0, 0, 0.5, 0, 100.0], 50.0, 8.0, 0.3, 20.0),
        ([0, 0, 2.5, 0, 100.0], 60.0, 6.0, 0.3, 50.0),  # turning on the spot first
        ([0, 0, 0, 0, 60.0], 50.0, 8.0, 0.5, 40.0),  # SOC_ref out of reach
        ([0, 0, 0, 0, 100.0], 17.0, 3.0, 0.3, 20.0),
    ],
)
def test_fatrop_solves_the_same_batch_problem_as_ipopt(
    x0: list[float], length: float, v_max: float, alpha: float, soc_ref: float
) -> None:
    # the same problem laid out stage by stage (T carried as a state), the same tolerance
    x = np.array(x0)
    a = BatchOCP(Level0Settings(batch_solver="ipopt")).solve(x, length, v_max, alpha, soc_ref)
    b = BatchOCP(Level0Settings(batch_solver="fatrop")).solve(x, length, v_max, alpha, soc_ref)
    assert not a["solver_failed"] and not b["solver_failed"]
    assert b["time_continuous"] == pytest.approx(a["time_continuous"], abs=1e-3)
    assert abs(len(b["inputs"]) - len(a["inputs"])) <= 1  # within one step of the dt grid
    for flag in ("soc_violated", "soc_relaxed", "deadline_violated"):
        assert a[flag] == b[flag], flag
    np.testing.assert_allclose(b["states"][-1], a["states"][-1], atol=0.05)
    assert not a["solver_fallback"] and not b["solver_fallback"]


def test_a_problem_fatrop_fails_is_solved_on_ipopt_and_flagged(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """fatrop is made to fail every solve (its answer dropped); IPOPT then solves the same
    problem from the same start: IPOPT's plan, bit for bit, flagged as a fallback."""
    x, args = np.array([0.3, -0.2, 0.5, 0.0, 90.0]), (50.0, 8.0, 0.4, 40.0)
    real = BatchOCP._call
    kinds: list[str] = []

    def fatrop_fails(self: BatchOCP, m: int, kind: str, *rest: object) -> np.ndarray | None:
        kinds.append(kind)
        out = real(self, m, kind, *rest)  # type: ignore[arg-type]
        return None if kind == "fatrop" else out

    ipopt = BatchOCP(Level0Settings(batch_solver="ipopt")).solve(x, *args)
    monkeypatch.setattr(BatchOCP, "_call", fatrop_fails)
    r = BatchOCP(Level0Settings(batch_solver="fatrop")).solve(x, *args)
    assert kinds == ["fatrop", "ipopt"]  # with the SOC row: fatrop, then IPOPT
    assert r["solver_fallback"] and not r["solver_failed"] and not r["soc_relaxed"]
    assert r["time_continuous"] == ipopt["time_continuous"]
    np.testing.assert_array_equal(r["states"], ipopt["states"])
    assert not ipopt["solver_fallback"]
