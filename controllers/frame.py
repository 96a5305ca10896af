"""The edge frame: origin at the departure node, x-axis towards the goal node.

DM0 plans in this frame so that the heading bound |θ| <= π of eq. (CTcons) is imposed on the
heading relative to the edge (no wrap-around inside a prediction) and so that the safe set of
an edge is independent of where the edge lies on the map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.dynamics import THETA, wrap_angle


@dataclass(frozen=True, slots=True)
class EdgeFrame:
    origin: tuple[float, float]
    goal: tuple[float, float]
    # derived once: DM0 maps the state into this frame every control step
    length: float = field(init=False, repr=False, compare=False)
    phi: float = field(init=False, repr=False, compare=False)
    _cos: float = field(init=False, repr=False, compare=False)
    _sin: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        dz, dy = self.goal[0] - self.origin[0], self.goal[1] - self.origin[1]
        length, phi = math.hypot(dz, dy), math.atan2(dy, dz)
        if length <= 1e-9:
            raise ValueError("goal: must differ from the departure position")
        for name, value in (("length", length), ("phi", phi)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_cos", math.cos(phi))
        object.__setattr__(self, "_sin", math.sin(phi))

    def to_edge(self, x: np.ndarray) -> np.ndarray:
        """World states (…, 5) → edge-frame states."""
        c, s = self._cos, self._sin
        x = np.asarray(x, dtype=float)
        out = x.copy()
        if x.ndim == 1:  # one state, every control step: on floats, the same operations
            dz, dy = float(x[0]) - self.origin[0], float(x[1]) - self.origin[1]
            out[0] = c * dz + s * dy
            out[1] = -s * dz + c * dy
            out[THETA] = wrap_angle(float(x[THETA]) - self.phi)
            return out
        dz, dy = x[..., 0] - self.origin[0], x[..., 1] - self.origin[1]
        out[..., 0] = c * dz + s * dy
        out[..., 1] = -s * dz + c * dy
        out[..., THETA] = wrap_angle(x[..., THETA] - self.phi)
        return out

    def to_world(self, x: np.ndarray) -> np.ndarray:
        """Edge-frame states (…, 5) → world states."""
        c, s = self._cos, self._sin
        x = np.asarray(x, dtype=float)
        out = x.copy()
        out[..., 0] = self.origin[0] + c * x[..., 0] - s * x[..., 1]
        out[..., 1] = self.origin[1] + s * x[..., 0] + c * x[..., 1]
        out[..., THETA] = wrap_angle(x[..., THETA] + self.phi)
        return out
