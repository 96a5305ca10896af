"""The true plant of Level 0: eq. (CTdyn) with the TRUE α of the edge, clipped to eq. (CTcons).

It calls the one model definition, ``controllers.dynamics.euler_step``; only α differs from
what the controller predicts with. Inputs are clipped to U, v to [0, V_max], soc to [0, 100]
(soc = 0 means the battery is empty; the engine strands the vehicle), and θ is wrapped to
[-π, π) because a heading is periodic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controllers.dynamics import DT, SOC, THETA, Constraints, V, euler_step, wrap_angle


@dataclass(slots=True)
class Plant:
    alpha: float
    constraints: Constraints
    dt: float = DT
    _u_bounds: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.alpha) and self.alpha >= 0):
            raise ValueError(f"alpha: must be a finite rate >= 0, got {self.alpha}")
        self._u_bounds = self.constraints.input_bounds()  # built once, used every step

    def step(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        c = self.constraints
        u = np.clip(np.asarray(u, dtype=float), *self._u_bounds)
        nxt = euler_step(np.asarray(x, dtype=float), u, self.alpha, self.dt)
        nxt[THETA] = wrap_angle(nxt[THETA])
        nxt[V] = min(max(nxt[V], 0.0), c.v_max)
        nxt[SOC] = min(max(nxt[SOC], c.soc_min), c.soc_max)
        return nxt
