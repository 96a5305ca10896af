"""Uniform-support bound estimation of SA1: eq. (pe) of the paper (one home).

For X ~ U(a, b) and n ≥ 2 i.i.d. samples with max M and min m, the paper
(adapting Bujarbaruah et al., proof in its Appendix) estimates

    â = max(a_min, M − (M − m) / (1 − P_E)^(1/(n−1)))
    b̂ = min(b_max, m + (M − m) / (1 − P_E)^(1/(n−1)))

Coverage: conditioned on the minimum m, the other n − 1 samples are i.i.d.
U(m, b), so P(M − m < c (b − m)) = c^(n−1) with c = (1 − P_E)^(1/(n−1)).
Hence P(b̂ ≥ b) = 1 − (1 − P_E) = P_E *exactly*, for every n ≥ 2; the same
holds for â ≤ a. Clipping to the priors never breaks coverage as long as the
prior contains the truth (a_min ≤ a, b ≤ b_max).

Degenerate cases (our choices, docs/level1.md):
- n < 2: the formula is undefined; the prior (a_min, b_max) stands.
- M = m with n ≥ 2: the formula gives the point â = b̂ = m, as the Appendix's
  estimate X_1 + (X_n − X_1)/α^(1/(n−1)) does. For a continuous law this has
  probability 0; it happens for a deterministic quantity (e.g. an edge time of a
  converged controller), where m is the truth. We keep the formula.
- A sample outside the prior (the prior was wrong): the bound is never tighter
  than the data, b̂ ≥ M and â ≤ m, so a plan never assumes less than was seen.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planners.settings import check_confidence


def _check(p_e: float) -> None:
    try:
        check_confidence(p_e)
    except ValueError as e:
        raise ValueError(f"p_e: {e}") from None


def pe_bounds_from_stats(
    n: np.ndarray | int,
    m: np.ndarray | float,
    big_m: np.ndarray | float,
    p_e: float,
    a_min: np.ndarray | float,
    b_max: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (pe), vectorised over edges, from sample count ``n``, min ``m`` and max ``big_m``.

    Returns (â, b̂) as arrays broadcast over the inputs.
    """
    _check(p_e)
    n = np.asarray(n, dtype=float)
    m = np.asarray(m, dtype=float)
    big_m = np.asarray(big_m, dtype=float)
    a_min = np.asarray(a_min, dtype=float)
    b_max = np.asarray(b_max, dtype=float)
    if np.any(a_min > b_max):
        raise ValueError("priors: a_min must be ≤ b_max")
    enough = n >= 2
    with np.errstate(divide="ignore", invalid="ignore"):
        # c = (1 − P_E)^(1/(n−1)); where n < 2 the value is unused.
        c = np.where(enough, (1.0 - p_e) ** (1.0 / np.where(enough, n - 1.0, 1.0)), 1.0)
        width = np.where(enough, (big_m - m) / c, 0.0)
    lo = np.where(enough, np.minimum(np.maximum(a_min, big_m - width), m), a_min)
    hi = np.where(enough, np.maximum(np.minimum(b_max, m + width), big_m), b_max)
    return np.broadcast_to(lo, np.broadcast(lo, hi).shape), np.broadcast_to(
        hi, np.broadcast(lo, hi).shape
    )


def pe_bounds(
    samples: Sequence[float] | np.ndarray, p_e: float, a_min: float, b_max: float
) -> tuple[float, float]:
    """Eq. (pe) for one edge from its raw samples: returns (â, b̂)."""
    x = np.asarray(samples, dtype=float)
    if x.size and not np.all(np.isfinite(x)):
        raise ValueError("samples: must be finite")
    if x.size < 2:
        _check(p_e)
        if a_min > b_max:
            raise ValueError("priors: a_min must be ≤ b_max")
        return float(a_min), float(b_max)
    lo, hi = pe_bounds_from_stats(x.size, x.min(), x.max(), p_e, a_min, b_max)
    return float(lo), float(hi)
