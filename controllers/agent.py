"""Level 0 of one vehicle: SA0 and DM0 wired together (what the engine drives)."""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from controllers.dm0 import DecisionMaker0
from controllers.dynamics import SOC, V
from controllers.frame import EdgeFrame
from controllers.sa0 import SituationalAwareness0
from controllers.settings import Level0Settings
from controllers.signals import BatchPlan, EdgeTrajectory, Plan0


class Level0Agent:
    """SA0 + DM0 of one vehicle with the step-wise interface of the engine."""

    def __init__(self, settings: Level0Settings | None = None, alpha_max: float = 0.5) -> None:
        """``alpha_max``: the highest energy rate the plant can have (eq. alpha), SA0's prior
        unless the settings give one; a lower prior would make the first traversal of every
        edge plan with less energy than it may take."""
        self.settings = settings or Level0Settings()
        prior = self.settings.alpha_prior
        self.sa0 = SituationalAwareness0(alpha_max if prior is None else prior, self.settings.dt)
        self.dm0 = DecisionMaker0(self.settings)
        self._edge: Hashable | None = None

    def begin_edge(
        self,
        edge: Hashable,
        start: np.ndarray,
        goal: tuple[float, float],
        soc_ref: float,
        v_max: float,
        time_budget: float | None = None,
        origin: tuple[float, float] | None = None,
        departure: bool = True,
    ) -> BatchPlan:
        """Departure on ``edge`` (or, ``departure`` False, a re-plan of the edge begun): α̂
        from SA0, then the batch plan of DM0."""
        self._edge = edge
        alpha = self.sa0.alpha_hat(edge)
        return self.dm0.begin_edge(
            edge, start, goal, soc_ref, time_budget, v_max, alpha, origin, departure
        )

    def step(self, state: np.ndarray) -> tuple[np.ndarray, Plan0]:
        return self.dm0.step(state)

    def is_arrived(self, state: np.ndarray) -> bool:
        return self.dm0.is_arrived(state)

    def end_edge(self, trajectory: EdgeTrajectory) -> float | None:
        """Arrival: :meth:`finish_traversal` of a traversal that did not strand."""
        return self.finish_traversal(trajectory, stranded=False)

    def finish_traversal(
        self,
        trajectory: EdgeTrajectory,
        stranded: bool,
        edge: Hashable | None = None,
        frame: EdgeFrame | None = None,
    ) -> float | None:
        """What Level 0 learns from one traversal: the one home of the rule, for the engine,
        the edge experiment and a restored history alike. Returns SA0's α̂ of the edge, or
        None when nothing was learned.

        Every step measured feeds SA0 (eq. alphaestimate), except the last step of a
        traversal that emptied the battery (its SOC was clipped at 0, which would understate
        α); DM0 keeps the trajectory in the edge's safe set only if it ended at the node.
        ``edge``/``frame`` default to the edge begun last, which this closes.
        """
        if edge is None or frame is None:
            edge, frame = self.dm0.close_edge()
        states, inputs = np.asarray(trajectory.states), np.asarray(trajectory.inputs)
        if stranded:
            states, inputs = states[:-1], inputs[:-1]
        if inputs.shape[0] < 1:
            return None  # no step (the node was within tolerance at departure)
        self.dm0.store(edge, frame, EdgeTrajectory(states, inputs))
        return self.sa0.update(edge, states[:, V], states[:, SOC])
