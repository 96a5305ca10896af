import numpy as np

from controllers.frame import EdgeFrame


def test_one_state_maps_as_a_row_of_many_bit_for_bit() -> None:
    """DM0 maps one state per control step on floats; the array path is the definition."""
    rng = np.random.default_rng(2)
    for _ in range(500):
        frame = EdgeFrame(tuple(rng.normal(size=2) * 50.0), tuple(rng.normal(size=2) * 50.0))
        x = rng.normal(size=5) * 30.0
        assert np.array_equal(frame.to_edge(x), frame.to_edge(x[None, :])[0])
        np.testing.assert_allclose(frame.to_world(frame.to_edge(x))[:2], x[:2], atol=1e-9)
