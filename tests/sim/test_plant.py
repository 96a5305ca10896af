import numpy as np

from controllers.dynamics import Constraints, euler_step, wrap_angle
from sim.plant import Plant


def test_plant_is_the_model_with_true_alpha_and_clips() -> None:
    p = Plant(0.3, Constraints(5.0))
    x = np.array([0.0, 0.0, 0.0, 4.9, 50.0])
    nxt = p.step(x, np.array([9.0, 0.0]))  # a clipped to 5 then v clipped to 5
    assert nxt[3] == 5.0
    np.testing.assert_allclose(nxt[:3], euler_step(x, np.array([5.0, 0.0]), 0.3)[:3])
    assert nxt[4] == 50.0 - 0.3 * 4.9 * 0.1
    wrapped = p.step(np.array([0, 0, 3.1, 0, 50.0]), np.array([0.0, 1.5]))
    assert -np.pi <= wrapped[2] < np.pi


def test_plant_step_is_clip_then_model_then_state_bounds_bit_for_bit() -> None:
    """The plant's float path against its definition on arrays: U clipped, eq. (CTdyn) with
    the true α, θ wrapped, v and soc clipped to X."""
    rng = np.random.default_rng(5)
    c = Constraints(8.0)
    p = Plant(0.3, c)
    lo, hi = c.input_bounds()
    for _ in range(2000):
        x = rng.normal(size=5) * rng.choice([0.1, 1.0, 10.0])
        x[4] = rng.uniform(-1.0, 101.0)
        u = rng.normal(size=2) * 6.0
        want = euler_step(x, np.clip(u, lo, hi), 0.3)
        want[2] = wrap_angle(want[2])
        want[3] = min(max(want[3], 0.0), c.v_max)
        want[4] = min(max(want[4], c.soc_min), c.soc_max)
        assert np.array_equal(p.step(x, u), want)
