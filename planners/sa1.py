"""SituationalAwareness1: learns the edge bounds (eq. (pe)) and tracks the plan.

Event driven: the engine calls ``observe`` whenever a vehicle reaches a node, with
the totals of the edge it just drove (ô1). SA1 then
- stores the sample (T, E) for the edge (undirected by default: R_ij = R_ji),
- updates x̂1 of the vehicle (node, SOC, time since the start of the day),
- keeps π̂1 = the states so far + the forecast of the rest of the plan under the
  current model m̂1 (the upper bounds), and
- tells whether to re-plan (``divergence``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.bounds import pe_bounds_from_stats
from planners.forecast import forecast
from planners.problem import ProblemData
from planners.settings import Level1Settings
from planners.signals import (
    EdgeBounds,
    EdgeObservation,
    FleetPlan,
    PlanStatus,
    VehiclePlan,
    VehicleState,
)


def edge_key(i: int, j: int, directed: bool = False) -> tuple[int, int]:
    """The edge a traversal i → j is a sample of: (i, j) if directed, else (min, max)."""
    return (i, j) if directed else (min(i, j), max(i, j))


@dataclass(frozen=True)
class Divergence:
    """How the vehicle diverges from its plan, and whether a re-plan is of any use.

    ``reasons`` are reported whenever a test fires (empty = on plan). ``at_end``: the vehicle
    is at its plan's last stop, so nothing is left to re-plan and ``replan`` is False even
    when it diverged (e.g. home late or emptier than planned).
    """

    vehicle: int
    reasons: tuple[str, ...]
    at_end: bool = False

    @property
    def replan(self) -> bool:
        return bool(self.reasons) and not self.at_end


class SituationalAwareness1:
    """SA1 of the paper; priors are (n, n) arrays (or scalars) of (a_min, b_max) per edge."""

    def __init__(
        self,
        n_nodes: int,
        time_prior: tuple[np.ndarray | float, np.ndarray | float],
        energy_prior: tuple[np.ndarray | float, np.ndarray | float],
        settings: Level1Settings | None = None,
    ) -> None:
        self.settings = settings or Level1Settings()
        self.n = int(n_nodes)
        shape = (self.n, self.n)
        self._prior = {}
        for name, (lo, hi) in (("time", time_prior), ("energy", energy_prior)):
            lo_a = np.broadcast_to(np.asarray(lo, dtype=float), shape).copy()
            hi_a = np.broadcast_to(np.asarray(hi, dtype=float), shape).copy()
            if not (np.all(np.isfinite(lo_a)) and np.all(np.isfinite(hi_a))):
                raise ValueError(f"{name}_prior: must be finite")
            if np.any(lo_a < 0) or np.any(lo_a > hi_a):
                raise ValueError(f"{name}_prior: need 0 ≤ a_min ≤ b_max on every edge")
            self._prior[name] = (lo_a, hi_a)
        self._samples: dict[tuple[int, int], list[tuple[float, float]]] = {}
        # What eq. (pe) reads of the samples, kept up to date sample by sample: per edge (both
        # directions when undirected) the count and, for q = 0 (time), 1 (energy), the least
        # and the largest sample. (Recomputed from the samples at every model, it was ~1.6 % of
        # a paper run: a model follows every arrival.)
        self._count = np.zeros(shape)
        self._least = np.zeros((2, *shape))
        self._most = np.zeros((2, *shape))
        self._model: EdgeBounds | None = None
        self._states: dict[int, list[VehicleState]] = {}
        self._plans: dict[int, VehiclePlan] = {}
        self._plan_model: dict[int, EdgeBounds] = {}
        self._progress: dict[int, int] = {}

    # ----- learning -------------------------------------------------------------------
    def edge_key(self, i: int, j: int) -> tuple[int, int]:
        """:func:`edge_key` with this SA1's ``directed`` setting."""
        return edge_key(i, j, self.settings.directed)

    def add_sample(self, i: int, j: int, time: float, energy: float) -> None:
        """Store one traversal's totals for edge (i, j)."""
        if not (0 <= i < self.n and 0 <= j < self.n) or i == j:
            raise ValueError(f"edge ({i}, {j}): not an edge of {self.n} nodes")
        if not (np.isfinite(time) and np.isfinite(energy)) or time < 0 or energy < 0:
            raise ValueError(f"edge ({i}, {j}): sample (T={time}, E={energy}) must be finite, ≥ 0")
        key = self.edge_key(i, j)
        xs = self._samples.setdefault(key, [])
        sample = (float(time), float(energy))
        xs.append(sample)
        first = len(xs) == 1
        for a, b in [key] if self.settings.directed else [key, key[::-1]]:
            self._count[a, b] = len(xs)
            for q in (0, 1):
                self._least[q, a, b] = sample[q] if first else min(self._least[q, a, b], sample[q])
                self._most[q, a, b] = sample[q] if first else max(self._most[q, a, b], sample[q])
        self._model = None

    def samples(self, i: int, j: int) -> list[tuple[float, float]]:
        return list(self._samples.get(self.edge_key(i, j), []))

    def model(self) -> EdgeBounds:
        """m̂1: eq. (pe) bounds of T and E on every edge (priors where n < 2)."""
        if self._model is None:
            cnt = self._count.copy()
            out = []
            for q, name in ((0, "time"), (1, "energy")):
                lo, hi = pe_bounds_from_stats(
                    cnt, self._least[q], self._most[q], self.settings.p_e, *self._prior[name]
                )
                lo, hi = np.array(lo), np.array(hi)
                np.fill_diagonal(lo, 0.0)
                np.fill_diagonal(hi, 0.0)
                lo.setflags(write=False)
                hi.setflags(write=False)
                out.append((lo, hi))
            cnt.setflags(write=False)
            self._model = EdgeBounds(out[0][0], out[0][1], out[1][0], out[1][1], cnt)
        return self._model

    # ----- state and plan tracking ----------------------------------------------------
    def start_day(self, states: list[VehicleState], plan: FleetPlan | None = None) -> None:
        """Reset x̂1 to the start-of-day states and (optionally) record the day's plan."""
        self._states = {s.vehicle: [s] for s in states}
        self._plans.clear()
        self._plan_model.clear()
        self._progress.clear()
        if plan is not None:
            for p in plan.plans:
                self.set_plan(p)

    def set_plan(self, plan: VehiclePlan) -> None:
        """Record π1,i (a new plan or a re-plan); its first stop is the current node."""
        self._plans[plan.vehicle] = plan
        self._plan_model[plan.vehicle] = self.model()
        self._progress[plan.vehicle] = 0

    def observe(self, obs: EdgeObservation) -> VehicleState:
        """Handle ô1 at a node arrival: learn the edge sample and update x̂1."""
        self.add_sample(obs.from_node, obs.to_node, obs.time, obs.energy)
        state = VehicleState(obs.vehicle, obs.to_node, obs.arrival_soc, obs.arrival_time)
        self._states.setdefault(obs.vehicle, []).append(state)
        plan = self._plans.get(obs.vehicle)
        if plan is not None:
            k = self._progress[obs.vehicle]
            if k + 1 < len(plan.stops) and plan.stops[k + 1].node == obs.to_node:
                self._progress[obs.vehicle] = k + 1
        return state

    def plan_rest(self, vehicle: int) -> tuple[int, ...]:
        """The nodes π1,i still has to visit, from the vehicle's node to the depot.

        Empty when the vehicle has no plan or is not where its plan expects it.
        """
        plan = self._plans.get(vehicle)
        if plan is None:
            return ()
        k = self._progress[vehicle]
        if plan.stops[k].node != self.state(vehicle).node:
            return ()
        return tuple(s.node for s in plan.stops[k:])

    def state(self, vehicle: int) -> VehicleState:
        """x̂1,i: the latest state of the vehicle."""
        return self._states[vehicle][-1]

    def plan_status(self, vehicle: int, problem: ProblemData) -> PlanStatus:
        """π̂1,i: states so far + forecast of the remaining stops under the current model.

        The forecast (:func:`planners.forecast.forecast`) starts from x̂1,i and applies the
        current upper bounds T̂, Ê and the problem's charging rule; it is feasible if SOC
        stays ≥ reserve and the vehicle is back by the time limit.
        """
        plan = self._plans[vehicle]
        k = self._progress[vehicle]
        cur = self.state(vehicle)
        m = self.model()
        weights = (m.time_hi, m.energy_hi)
        fc, ok = forecast(vehicle, plan.stops[k:], cur.soc, cur.time, weights, problem,
                          problem.charging)  # fmt: skip
        return PlanStatus(vehicle, tuple(self._states[vehicle]), fc, k + 1, ok)

    def divergence(self, vehicle: int, problem: ProblemData) -> Divergence:
        """Re-planning test at a node arrival (thresholds in Level1Settings).

        Reasons: SOC below SOC_ref by more than ``soc_threshold``; time past k_ref by more
        than ``time_threshold``; the upper bounds summed over the plan's remaining edges
        rose by more than ``model_change_threshold`` (relative) since the plan was made;
        or the forecast π̂1 under the current model is infeasible. At the plan's last stop
        the reasons are still reported but ``replan`` is False (nothing left to re-plan).
        """
        plan = self._plans.get(vehicle)
        if plan is None:
            return Divergence(vehicle, ())
        s = self.settings
        k = self._progress[vehicle]
        ref, cur = plan.stops[k], self.state(vehicle)
        reasons = []
        if cur.node != ref.node:
            reasons.append(f"off plan: at node {cur.node}, plan expects {ref.node}")
        if cur.soc < ref.soc_ref - s.soc_threshold:
            reasons.append(f"SOC {cur.soc:.3g} below SOC_ref {ref.soc_ref:.3g}")
        if cur.time > ref.k_ref + s.time_threshold:
            reasons.append(f"time {cur.time:.4g} s past k_ref {ref.k_ref:.4g} s")
        legs = [
            (a.node, b.node) for a, b in zip(plan.stops[k:-1], plan.stops[k + 1 :], strict=True)
        ]
        if legs:
            old, new = self._plan_model[vehicle], self.model()
            for name, o_hi, n_hi in (
                ("time", old.time_hi, new.time_hi),
                ("energy", old.energy_hi, new.energy_hi),
            ):
                before = sum(float(o_hi[a, b]) for a, b in legs)
                after = sum(float(n_hi[a, b]) for a, b in legs)
                # One-sided: a fall leaves the plan safer than thought, and re-planning on it
                # would only spend the margin (less charge, tighter times).
                if before > 0 and (after - before) / before > s.model_change_threshold:
                    reasons.append(
                        f"model change: {name} bound of the rest rose {before:.4g}→{after:.4g}"
                    )
            if cur.node == ref.node and not self.plan_status(vehicle, problem).forecast_feasible:
                reasons.append("forecast under the current model is infeasible")
        at_end = cur.node == ref.node and not legs
        return Divergence(vehicle, tuple(reasons), at_end)
