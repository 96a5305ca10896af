import numpy as np

from controllers.agent import Level0Agent
from controllers.dm0 import DecisionMaker0
from controllers.dynamics import Constraints
from controllers.sa0 import SituationalAwareness0
from controllers.signals import EdgeTrajectory
from sim.plant import Plant


def _drive(agent: Level0Agent, alpha: float, heading: float = 0.0, soc_ref: float = 50.0):
    plant = Plant(alpha, Constraints(8.0))
    x = np.array([0.0, 0.0, heading, 0.0, 90.0])
    agent.begin_edge("e", x, (40.0, 0.0), soc_ref, 8.0)
    xs, us = [x], []
    for _ in range(1000):
        if agent.is_arrived(x):
            break
        u, _ = agent.step(x)
        x = plant.step(x, u)
        xs.append(x)
        us.append(u)
    traj = EdgeTrajectory(np.array(xs), np.array(us))
    agent.end_edge(traj)
    return traj


def test_lmpc_reaches_node_with_soc_ref_when_alpha_below_estimate() -> None:
    agent = Level0Agent()
    # SOC_ref just below what α̂ = 0.5 over the straight 40 m leaves: 90 - 20 = 70
    traj = _drive(agent, alpha=0.45, soc_ref=69.5)
    end = traj.states[-1]
    assert np.hypot(end[0] - 40.0, end[1]) <= 0.2 and end[3] <= 0.05
    assert end[4] >= 69.5
    assert agent.dm0.counters.total == 0


def test_turning_start_arrives() -> None:
    traj = _drive(Level0Agent(), alpha=0.3, heading=1.5)
    end = traj.states[-1]
    assert np.hypot(end[0] - 40.0, end[1]) <= 0.2 and end[3] <= 0.05


def test_forced_failure_uses_fallback_and_arrives() -> None:
    agent = Level0Agent()
    agent.dm0.force_failures(range(20, 45))  # 25 consecutive failures > N: shifted then batch
    traj = _drive(agent, alpha=0.3)
    c = agent.dm0.counters
    assert c.shifted > 0 and c.batch > 0 and c.failures >= 25
    end = traj.states[-1]
    assert np.hypot(end[0] - 40.0, end[1]) <= 0.2 and end[3] <= 0.05


def test_reusing_an_edge_key_for_another_geometry_is_an_error() -> None:
    import pytest

    agent = Level0Agent()
    _drive(agent, alpha=0.3)
    with pytest.raises(ValueError, match="edge"):
        agent.begin_edge("e", np.array([0, 0, 0, 0, 90.0]), (70.0, 0.0), 50.0, 8.0)


def test_bad_inputs_are_value_errors() -> None:
    import pytest

    agent = Level0Agent()
    with pytest.raises(ValueError, match="soc_ref"):
        agent.begin_edge("e", np.array([0, 0, 0, 0, 90.0]), (40.0, 0.0), 120.0, 8.0)
    with pytest.raises(ValueError, match="start"):
        agent.begin_edge("e", np.array([0, 0, 0, 90.0]), (40.0, 0.0), 50.0, 8.0)


def test_a_traversal_does_not_depend_on_earlier_solves() -> None:
    """A vehicle's LMPC keeps qpOASES's warm-start memory from one QP to the next; reset at
    every departure, it must not carry into the next traversal (a resumed run starts with
    fresh solvers and must compute the same numbers)."""
    agent = Level0Agent()
    first = _drive(agent, alpha=0.3)
    _drive(agent, alpha=0.4, heading=1.2)  # the same solver, other QPs in between
    agent.dm0.safe_sets.clear()  # forget what was learned: only the solver's memory is left
    agent.sa0 = SituationalAwareness0(0.5, agent.settings.dt)
    again = _drive(agent, alpha=0.3)
    np.testing.assert_array_equal(first.states, again.states)
    np.testing.assert_array_equal(first.inputs, again.inputs)


def test_batch_fallback_at_rest_off_the_node_plans_again_and_arrives() -> None:
    dm = DecisionMaker0()
    dm.begin_edge("e", np.array([0, 0, 0, 0, 90.0]), (40.0, 0.0), 50.0, None, 8.0, 0.3)
    dm.force_failures(range(1000))  # the LMPC never answers: batch fallback throughout
    # at rest 0.35 m short of the node: the nearest batch state is the plan's end ("brake")
    x = np.array([39.65, 0.03, 0.1, 0.0, 80.0])
    plant = Plant(0.3, Constraints(8.0))
    for _ in range(100):
        if dm.is_arrived(x):
            break
        u, plan = dm.step(x)
        x = plant.step(x, u)
    assert dm.is_arrived(x), f"at rest {np.hypot(x[0] - 40.0, x[1]):.2f} m from the node"
    assert dm.counters.replans == 1 and dm.counters.batch == dm._k
    assert plan.source == "batch" and plan.states().shape[1] == 5
