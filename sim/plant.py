"""The true plant of Level 0: eq. (CTdyn) with the TRUE α of the edge, clipped to eq. (CTcons).

It calls the one model definition, ``controllers.dynamics.euler_floats`` (``euler_step`` on
plain floats: one step of the plant runs every control step); only α differs from
what the controller predicts with. Inputs are clipped to U, v to [0, V_max], soc to [0, 100]
(soc = 0 means the battery is empty; the engine strands the vehicle), and θ is wrapped to
[-π, π) because a heading is periodic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controllers.dynamics import DT, SOC, THETA, Constraints, V, euler_floats, wrap_angle


@dataclass(slots=True)
class Plant:
    alpha: float
    constraints: Constraints
    dt: float = DT

    def __post_init__(self) -> None:
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"alpha: must be a finite rate >= 0, got {self.alpha}")

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        c = self.constraints
        # U as np.clip(u, lo, hi) = min(max(u, lo), hi) would clip it, on floats
        a = min(max(float(u[0]), -c.a_max), c.a_max)
        delta = min(max(float(u[1]), -c.delta_max), c.delta_max)
        z, y, theta, v, soc = euler_floats(
            float(x[0]), float(x[1]), float(x[THETA]), float(x[V]), float(x[SOC]),
            a, delta, self.alpha, self.dt,
        )  # fmt: skip
        return np.array(
            [
                z,
                y,
                wrap_angle(theta),
                min(max(v, 0.0), c.v_max),
                min(max(soc, c.soc_min), c.soc_max),
            ]
        )
