import itertools

import pytest

from sim.edge_experiment import EdgeExperimentConfig, run_edge_experiment


def test_repeated_traversals_time_never_increases_more_than_a_step() -> None:
    res = run_edge_experiment(EdgeExperimentConfig(length=40.0, heading=0.8, iterations=4))
    its = res["iterations"]
    assert all(it["arrived"] for it in its)
    times = [it["executed_time"] for it in its]
    for a, b in itertools.pairwise(times):
        assert b <= a + 0.1 + 1e-9
    # SA0: α̂ falls from the prior to the measured α after the first traversal
    assert its[0]["alpha_hat"] == 0.5
    assert its[1]["alpha_hat"] == pytest.approx(0.3, rel=1e-6)
    assert all(it["soc_arrival"] >= it["soc_ref"] for it in its)


def test_bad_config_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="length"):
        EdgeExperimentConfig(length=-1.0)


@pytest.mark.parametrize(
    ("length", "v_max", "heading", "alpha"), [(37.0, 7.0, 0.0, 0.3), (53.0, 8.0, 2.7, 0.2)]
)
def test_executed_time_does_not_rise_with_alpha_fixed(
    length: float, v_max: float, heading: float, alpha: float
) -> None:
    # issue 17: 6.7, 6.7, 6.8, 6.7, 6.8, ... s while the a² regulariser broke ties
    cfg = EdgeExperimentConfig(
        length=length, v_max=v_max, heading=heading, alpha=(alpha, alpha), iterations=8
    )
    its = run_edge_experiment(cfg)["iterations"]
    assert all(it["arrived"] and it["fallbacks"] == 0 for it in its)
    times = [round(it["executed_time"], 6) for it in its]
    assert all(b <= a for a, b in itertools.pairwise(times)), times


def test_a_slow_edge_keeps_to_its_batch_plan() -> None:
    # at V_max 3 the LMPC braked at about -3.2 m/s² and ended 3 steps behind its plan
    res = run_edge_experiment(
        EdgeExperimentConfig(length=17.0, v_max=3.0, alpha=(0.3, 0.3), iterations=4)
    )
    for it in res["iterations"]:
        assert it["executed_time"] <= it["planned_time"] + 0.1 + 1e-9
        assert it["executed_time"] <= 1.03 * res["analytic_min_time"]
        assert min(it["trace"]["a"]) == pytest.approx(-5.0)  # brakes as hard as it may
