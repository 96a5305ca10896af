"""DM0's cache of batch plans (eq. batch): a plan solved before, reused at a like departure.

The dynamics of z, y, θ, v in eq. (CTdyn) do not contain α, and the cost of eq. (batch) does
not contain the SOC: without its SOC row, the batch problem's optimum (its states z, y, θ, v
and inputs) depends on the start pose, the edge and its speed limit only. With that row
inactive (SOC_T > SOC_ref) it is the same optimum. So a plan solved on an earlier departure
from (nearly) the same pose can be reused: its SOC column is re-simulated with today's α̂ from
today's SOC, and it is used only if it then meets SOC_ref (else the problem is solved). On the
paper preset about half the departures repeat a pose (the vehicle left the same node after
arriving from the same one).

Entries are the SOC-free optima only: a plan whose SOC row was active (it ends at SOC_ref) or
whose solve failed is not kept. One cache per vehicle (its DM0), like the LMPC's solver: what a
vehicle plans does not depend on the rest of the fleet, and a restored history replays a
vehicle's departures in their order (:meth:`DecisionMaker0.replay_departure`), so a resumed
run has the cache an uninterrupted one has.
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import dataclass

import numpy as np

from controllers.dynamics import SOC, THETA, V, euler_floats

# a kept plan ends at least this far above SOC_ref [SOC-%]: its SOC row was inactive (an
# active row ends within IPOPT's tolerance of SOC_ref, plus the resampling's α̂ × ~7 mm)
_INACTIVE_MARGIN = 0.05
_PER_EDGE = 8  # entries kept per (edge, speed limit): the most recent


@dataclass(frozen=True, slots=True)
class CachedPlan:
    """A batch plan on the dt grid (edge frame) from the start pose ``states[0]``."""

    states: np.ndarray  # K+1 rows [z, y, θ, v, soc] (the SOC column as first solved)
    inputs: np.ndarray  # K rows [a, δ]
    time_continuous: float
    intervals: int
    solver_fallback: bool


class BatchPlanCache:
    """Plans per (edge, v_max), looked up by start pose: heading within ``heading_tol`` [rad]
    and position within ``offset_tol`` [m] of the entry's start, speed within ``speed_tol``."""

    def __init__(self, dt: float, heading_tol: float, offset_tol: float, speed_tol: float) -> None:
        self.dt = dt  # the plans' grid (DM0's, fixed by its settings)
        self.heading_tol, self.offset_tol, self.speed_tol = heading_tol, offset_tol, speed_tol
        self._plans: dict[tuple[Hashable, float], list[CachedPlan]] = {}
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return sum(len(v) for v in self._plans.values())

    def clear(self) -> None:
        self._plans.clear()
        self.hits = self.misses = 0

    def lookup(
        self,
        edge: Hashable,
        x0: np.ndarray,
        v_max: float,
        alpha_hat: float,
        soc_ref: float,
        soc_tol: float,
    ) -> tuple[CachedPlan, np.ndarray] | None:
        """The nearest entry whose plan, its SOC re-simulated from ``x0``'s SOC with
        ``alpha_hat``, ends at or above ``soc_ref − soc_tol``: (entry, its states with that
        SOC column); None (a miss) if there is none."""
        best: tuple[float, CachedPlan] | None = None
        for plan in self._plans.get((edge, v_max), ()):
            s0 = plan.states[0]
            dth = abs(s0[THETA] - x0[THETA])
            dpos = math.hypot(s0[0] - x0[0], s0[1] - x0[1])
            if dth > self.heading_tol or dpos > self.offset_tol:
                continue
            if abs(s0[V] - x0[V]) > self.speed_tol:
                continue
            score = dth / self.heading_tol + dpos / self.offset_tol
            if best is None or score < best[0]:
                best = (score, plan)
        if best is not None:
            plan = best[1]
            states = resimulate_soc(plan, float(x0[SOC]), alpha_hat, self.dt)
            if states[-1, SOC] >= soc_ref - soc_tol:
                self.hits += 1
                return plan, states
        self.misses += 1
        return None

    def keep(
        self, edge: Hashable, v_max: float, plan: CachedPlan, soc_ref: float, relaxed: bool
    ) -> bool:
        """Keep a freshly solved plan if it is a SOC-free optimum: solved without the SOC row
        (``relaxed``) or with that row inactive, and never at the SOC >= 0 bound."""
        end_soc = float(plan.states[-1, SOC])
        if end_soc <= _INACTIVE_MARGIN or not (relaxed or end_soc > soc_ref + _INACTIVE_MARGIN):
            return False
        entries = self._plans.setdefault((edge, v_max), [])
        entries.append(plan)
        del entries[:-_PER_EDGE]
        return True


def resimulate_soc(plan: CachedPlan, soc0: float, alpha: float, dt: float) -> np.ndarray:
    """The plan's states with SOC stepped from ``soc0`` with rate ``alpha`` (eq. CTdyn on the
    dt grid, as the batch plan's resampling steps it): z, y, θ, v do not depend on α or SOC,
    so they come out the same."""
    states = plan.states.copy()
    soc = soc0
    states[0, SOC] = soc
    for k, v in enumerate(plan.states[:-1, V].tolist()):
        soc = euler_floats(0.0, 0.0, 0.0, v, soc, 0.0, 0.0, alpha, dt)[4]
        states[k + 1, SOC] = soc
    return states
