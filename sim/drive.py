"""Driving an edge: Level 0 on the true plant, one control step at a time.

The one loop of eqs. (lmpc, lowlevelpi0) closed over the plant of eq. (CTdyn): the engine's
vehicle process (``sim/vehicle.py``, one ``env.timeout(dt)`` per step, with its stall
restarts, strand and late checks, trace) and the lone-edge experiment
(``sim/edge_experiment.py``) both iterate it and stop it where their rules say.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from controllers.agent import Level0Agent
from controllers.signals import Plan0
from sim.plant import Plant


@dataclass(frozen=True, slots=True)
class ControlStep:
    """One control step: u0(k) and π0(k) of Level 0 from the state, then the plant's step."""

    u: np.ndarray
    pi0: Plan0
    x: np.ndarray  # the plant's state after the step
    step_s: float  # wall time of Level 0's step (SA0/DM0 + the LMPC solve)
    level0_s: float  # the same with the arrival test before it
    plant_s: float  # wall time of the plant's step


def drive_steps(agent: Level0Agent, plant: Plant, x: np.ndarray) -> Iterator[ControlStep]:
    """Steps from ``x`` (on the edge ``agent`` began) until Level 0 is at its node; ends
    there. The caller stops it early on its own rules (an empty battery, a time limit, a
    step cap) and may begin the edge again between two steps (a restart)."""
    while True:
        t0 = time.perf_counter()
        if agent.is_arrived(x):
            return
        t1 = time.perf_counter()
        u, pi0 = agent.step(x)
        t2 = time.perf_counter()
        x = plant.step(x, u)
        yield ControlStep(u, pi0, x, t2 - t1, t2 - t0, time.perf_counter() - t2)
