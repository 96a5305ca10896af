"""The Level 0 vehicle model: eq. (CTdyn) with the constraints of eq. (CTcons).

This module is the ONE definition of the unicycle with an energy state. The same
functions serve CasADi (symbolic ``SX``/``MX`` arguments, used by the batch OCP and the
LMPC) and numpy / plain floats (used by the true plant in ``sim/plant.py``), so the
prediction model m̂0 and the plant can differ only in the value of α.

State ``x = [z, y, θ, v, soc]``, input ``u = [a, δ]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

DT = 0.1
"""Euler sampling time of the paper's Level 0 [s]."""

NX = 5
NU = 2
Z, Y, THETA, V, SOC = range(NX)
A, DELTA = range(NU)

A_MAX = 5.0
"""|a| bound of eq. (CTcons) [m/s²]."""
DELTA_MAX = 0.5 * math.pi
"""|δ| bound of eq. (CTcons) [rad/s]."""
SOC_MIN, SOC_MAX = 0.0, 100.0


_SYMBOLIC = (ca.SX, ca.MX, ca.DM)


def _is_symbolic(*args: Any) -> bool:
    # a tuple, not a union: isinstance over a union costs ~3x more, and the plant calls this
    # every control step
    return any(isinstance(a, _SYMBOLIC) for a in args)


def rhs(x: Any, u: Any, alpha: Any) -> Any:
    """Right-hand side of eq. (CTdyn): ż = v cosθ, ẏ = v sinθ, θ̇ = δ, v̇ = a, soċ = -α v.

    Symbolic arguments give a CasADi column; numeric ones give a float ndarray of shape (5,).
    """
    theta, v = x[THETA], x[V]
    if _is_symbolic(x, u, alpha):
        return ca.vertcat(v * ca.cos(theta), v * ca.sin(theta), u[DELTA], u[A], -alpha * v)
    v = float(v)
    theta = float(theta)
    return np.array(
        [v * math.cos(theta), v * math.sin(theta), float(u[DELTA]), float(u[A]), -alpha * v]
    )


def euler_step(x: Any, u: Any, alpha: Any, dt: Any = DT) -> Any:
    """Euler discretisation of eq. (CTdyn): x⁺ = x + dt · f(x, u, α) (the paper's m̂0)."""
    if _is_symbolic(x, u, alpha, dt):
        return x + dt * rhs(x, u, alpha)
    z, y, theta, v, soc = map(float, x[:NX])
    nxt = euler_floats(z, y, theta, v, soc, float(u[A]), float(u[DELTA]), float(alpha), float(dt))
    return np.array(nxt)


def euler_floats(
    z: float, y: float, theta: float, v: float, soc: float, a: float, delta: float,
    alpha: float, dt: float,
) -> tuple[float, float, float, float, float]:  # fmt: skip
    """:func:`euler_step` on plain floats, the same operations in the same order (so the same
    bits as ``x + dt * rhs(x, u, α)`` on arrays): the plant and the batch plan's resampling
    step the model thousands of times a run, where numpy's per-call cost dominates."""
    return (
        z + dt * (v * math.cos(theta)),
        y + dt * (v * math.sin(theta)),
        theta + dt * delta,
        v + dt * a,
        soc + dt * (-alpha * v),
    )


@dataclass(frozen=True, slots=True)
class Constraints:
    """The sets X and U of eq. (CTcons) for one edge (V_max is edge-specific)."""

    v_max: float
    a_max: float = A_MAX
    delta_max: float = DELTA_MAX
    theta_max: float = math.pi
    soc_min: float = SOC_MIN
    soc_max: float = SOC_MAX

    def __post_init__(self) -> None:
        if not (self.v_max > 0 and math.isfinite(self.v_max)):
            raise ValueError(f"v_max: must be a positive finite speed, got {self.v_max}")

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of X; position is unconstrained."""
        lo = np.array([-np.inf, -np.inf, -self.theta_max, 0.0, self.soc_min])
        hi = np.array([np.inf, np.inf, self.theta_max, self.v_max, self.soc_max])
        return lo, hi

    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of U."""
        hi = np.array([self.a_max, self.delta_max])
        return -hi, hi

    def clip_input(self, u: np.ndarray) -> np.ndarray:
        lo, hi = self.input_bounds()
        clipped: np.ndarray = np.clip(u, lo, hi)
        return clipped


def wrap_angle(theta: Any) -> Any:
    """Map an angle (a float or an array of them) to [-π, π): headings are periodic, eq.
    (CTcons) bounds the representative. (numpy's remainder and Python's float % agree bit
    for bit: both take fmod and shift it to the divisor's sign.)"""
    return (theta + np.pi) % (2.0 * np.pi) - np.pi
