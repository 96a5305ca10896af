import itertools
import math

import numpy as np

from controllers.agent import Level0Agent
from controllers.dynamics import Constraints
from sim.drive import drive_steps
from sim.plant import Plant


def _edge() -> tuple[Level0Agent, Plant, np.ndarray]:
    agent = Level0Agent()
    x = np.array([0.0, 0.0, 0.4, 0.0, 100.0])
    agent.begin_edge("e", x, (30.0, 0.0), 20.0, 6.0)
    return agent, Plant(0.3, Constraints(6.0)), x


def test_the_steps_chain_the_plant_and_end_at_the_node() -> None:
    agent, plant, x = _edge()
    steps = list(drive_steps(agent, plant, x))
    assert 30 < len(steps) < agent.settings.max_steps
    prev = x
    for st in steps:  # each step is the plant's response to Level 0's input from the last
        np.testing.assert_array_equal(st.x, Plant(0.3, Constraints(6.0)).step(prev, st.u))
        assert st.level0_s >= st.step_s >= 0 and st.plant_s >= 0
        prev = st.x
    end = steps[-1].x
    assert agent.is_arrived(end)
    assert not any(agent.is_arrived(st.x) for st in steps[:-1])
    assert math.hypot(end[0] - 30.0, end[1]) <= agent.settings.node_tolerance


def test_a_caller_stops_it_where_its_rules_say() -> None:
    agent, plant, x = _edge()
    first = list(itertools.islice(drive_steps(agent, plant, x), 5))
    assert len(first) == 5 and not agent.is_arrived(first[-1].x)
