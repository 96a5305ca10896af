import casadi as ca
import numpy as np
import pytest

from controllers.dynamics import Constraints, euler_floats, euler_step, rhs


def test_same_model_symbolic_and_numeric() -> None:
    x = np.array([1.0, 2.0, 0.3, 4.0, 80.0])
    u = np.array([1.5, -0.2])
    xs, us = ca.SX.sym("x", 5), ca.SX.sym("u", 2)
    f = ca.Function("f", [xs, us], [euler_step(xs, us, 0.4)])
    np.testing.assert_allclose(np.asarray(f(x, u)).ravel(), euler_step(x, u, 0.4), atol=1e-12)
    nxt = euler_step(x, u, 0.4)
    assert nxt[4] == pytest.approx(80.0 - 0.4 * 4.0 * 0.1)


def test_constraints_reject_bad_vmax() -> None:
    with pytest.raises(ValueError, match="v_max"):
        Constraints(0.0)


def test_the_float_step_is_the_array_step_bit_for_bit() -> None:
    """euler_floats (the plant's and the resampling's path) computes x + dt·f(x, u, α) of
    the array path in the same order: the same bits, not merely close."""
    rng = np.random.default_rng(11)
    for _ in range(2000):
        x = rng.normal(size=5) * rng.choice([0.1, 1.0, 10.0, 100.0])
        u, alpha, dt = rng.normal(size=2) * 3.0, float(rng.random()), float(rng.random())
        want = x + dt * rhs(x, u, alpha)
        assert np.array_equal(euler_step(x, u, alpha, dt), want)
        assert np.array_equal(np.array(euler_floats(*x, *u, alpha, dt)), want)
