"""SA0: the conservative energy-rate estimate of Level 0, eq. (alphaestimate)."""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from controllers.dynamics import DT


def least_squares_alpha(v: np.ndarray, soc: np.ndarray, dt: float = DT) -> float | None:
    """α^r: least squares on the Euler form of eq. (socdelta), soc_{k+1} − soc_k = −α v_k dt.

    ``v`` and ``soc`` are the samples of one traversal (same length). Returns None when the
    vehicle did not move (no information on α).
    """
    v = np.asarray(v, dtype=float)
    soc = np.asarray(soc, dtype=float)
    if v.shape != soc.shape or v.ndim != 1:
        raise ValueError("v, soc: need two 1-D sample arrays of the same length")
    phi = v[:-1] * dt
    dsoc = np.diff(soc)
    denom = float(phi @ phi)
    if denom <= 1e-12:
        return None
    return float(-(phi @ dsoc) / denom)


class SituationalAwareness0:
    """SA0 of one vehicle: the per-edge α̂ of the model m̂0 (the state estimate x̂0 is the
    measured state: a full, noise-free observation)."""

    def __init__(self, alpha_prior: float = 0.5, dt: float = DT) -> None:
        if not alpha_prior > 0:
            raise ValueError(f"alpha_prior: must be positive, got {alpha_prior}")
        self.alpha_prior = alpha_prior
        self.dt = dt
        self._alpha_hat: dict[Hashable, float] = {}
        self._history: dict[Hashable, list[float]] = {}

    def alpha_hat(self, edge: Hashable) -> float:
        """α̂ of ``edge``: the prior α_max until the edge has been driven once."""
        return self._alpha_hat.get(edge, self.alpha_prior)

    def measured(self, edge: Hashable) -> list[float]:
        """The α^r measured on ``edge`` so far, oldest first."""
        return list(self._history.get(edge, []))

    def update(self, edge: Hashable, v: np.ndarray, soc: np.ndarray) -> float:
        """eq. (alphaestimate): α̂^r = max(α̂^{r−1}, α^r), the max over *measured* values only.

        The prior is not part of the max (it would pin α̂ at α_max forever).
        """
        alpha_r = least_squares_alpha(v, soc, self.dt)
        if alpha_r is None:
            return self.alpha_hat(edge)
        self._history.setdefault(edge, []).append(alpha_r)
        prev = self._alpha_hat.get(edge)
        self._alpha_hat[edge] = alpha_r if prev is None else max(prev, alpha_r)
        return self._alpha_hat[edge]
