"""The edge frame: origin at the departure node, x-axis towards the goal node.

DM0 plans in this frame so that the heading bound |θ| <= π of eq. (CTcons) is imposed on the
heading relative to the edge (no wrap-around inside a prediction) and so that the safe set of
an edge is independent of where the edge lies on the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.dynamics import THETA, wrap_angle


@dataclass(frozen=True, slots=True)
class EdgeFrame:
    origin: tuple[float, float]
    goal: tuple[float, float]

    def __post_init__(self) -> None:
        if self.length <= 1e-9:
            raise ValueError("goal: must differ from the departure position")

    @property
    def length(self) -> float:
        return math.hypot(self.goal[0] - self.origin[0], self.goal[1] - self.origin[1])

    @property
    def phi(self) -> float:
        return math.atan2(self.goal[1] - self.origin[1], self.goal[0] - self.origin[0])

    def to_edge(self, x: np.ndarray) -> np.ndarray:
        """World states (…, 5) → edge-frame states."""
        c, s = math.cos(self.phi), math.sin(self.phi)
        x = np.asarray(x, dtype=float)
        out = x.copy()
        dz, dy = x[..., 0] - self.origin[0], x[..., 1] - self.origin[1]
        out[..., 0] = c * dz + s * dy
        out[..., 1] = -s * dz + c * dy
        out[..., THETA] = wrap_angle(x[..., THETA] - self.phi)
        return out

    def to_world(self, x: np.ndarray) -> np.ndarray:
        """Edge-frame states (…, 5) → world states."""
        c, s = math.cos(self.phi), math.sin(self.phi)
        x = np.asarray(x, dtype=float)
        out = x.copy()
        out[..., 0] = self.origin[0] + c * x[..., 0] - s * x[..., 1]
        out[..., 1] = self.origin[1] + s * x[..., 0] + c * x[..., 1]
        out[..., THETA] = wrap_angle(x[..., THETA] + self.phi)
        return out
