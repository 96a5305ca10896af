"""Level 0's quality inside the engine, per day and per run: the one home of these checks.

Three things a user of Level 0 reads, and that an equivalence study compares between two
builds (``sim.equivalence``):

- **arrivals below SOC_ref beyond tolerance**: node arrivals whose plan held under the true
  α (on every edge of the vehicle's day-start plan so far, α_true × Level 0's planned path
  length fitted in the planned energy, and the start SOC within the battery) that arrived
  below SOC_ref by more than α_true × ``node_tolerance`` (a node counts as reached anywhere
  within that distance, so an arrival SOC is defined only up to it);
- **time rises with α̂ unchanged**: consecutive traversals of one directed edge by one
  vehicle from the same predecessor (both arrived, SOC-feasible batch plans, no restart)
  with α̂ and SOC_ref unchanged, where the second took more than one control step longer:
  the safe set of eq. (lmpc) should make that impossible;
- **LMPC fallbacks**: steps where the LMPC's QP failed and the shifted batch plan was
  applied instead (and, counted beside them, batch plans that fatrop failed and IPOPT
  solved, ``batch_fallbacks``, and those taken from DM0's plan cache, ``batch_cached``; and
  the LMPC's QPs that DAQP failed and qpOASES solved, ``qp_fallbacks``).

A day's record (:func:`day_quality`) is day-local plain data, stored with the day
(``days.level0``); the time rises pair traversals across days, so each day keeps its
eligible drives and :func:`run_quality` pairs them over the run.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from sim.config import RunConfig
from sim.results import DayResult

# (vehicle, predecessor or -1, from, to, executed time, α̂, SOC_ref) of an eligible drive
Drive = tuple[int, int, int, int, float, float, float]


def day_quality(
    day: DayResult, *, dt: float, node_tolerance: float, charge_rate: float, battery: float
) -> dict[str, Any]:
    """One day's Level 0 record: the arrival checks, fallbacks and its eligible drives."""
    checked = below = below_alpha = beyond = 0
    worst = 0.0
    fallbacks = restarts = relaxed = batch_fallbacks = cached = qp_fallbacks = 0
    drives: list[list[float | int]] = []
    for v in day.vehicles:
        for k, tr in enumerate(v.traversals):
            fallbacks += tr.fallbacks
            restarts += tr.restarts
            relaxed += tr.soc_relaxed
            batch_fallbacks += tr.batch_fallback
            cached += tr.batch_cached
            qp_fallbacks += tr.qp_fallbacks
            if tr.arrived and not tr.soc_violated and not tr.restarts:
                pred = v.traversals[k - 1].from_node if k else -1
                drives.append([v.vehicle, pred, tr.from_node, tr.to_node, tr.executed_time,
                               tr.alpha_hat, tr.soc_ref])  # fmt: skip
        if not v.plans:
            continue
        plan, ok = v.plans[0], True
        for k in range(1, min(len(v.visits), len(plan.nodes), len(v.traversals) + 1)):
            a, b = plan.nodes[k - 1], plan.nodes[k]
            tr = v.traversals[k - 1]
            if (tr.from_node, tr.to_node) != (a, b):  # off the day-start plan: not checked
                break
            start = plan.soc_ref[k - 1] + charge_rate * plan.charge_time[k - 1]
            path = tr.planned_energy / tr.alpha_hat
            ok &= tr.alpha_true * path <= start - plan.soc_ref[k]
            if ok and start <= battery:
                checked += 1
                short = v.visits[k].planned_soc - v.visits[k].soc
                if short > 1e-6:
                    below += 1
                    below_alpha += tr.alpha_true > tr.alpha_hat
                    beyond += short > tr.alpha_true * node_tolerance
                    worst = max(worst, short)
    return {
        "dt": dt,
        "arrivals_checked": checked,
        "arrivals_below": below,
        "arrivals_below_alpha_above": below_alpha,
        "arrivals_below_beyond_tol": beyond,
        "worst_shortfall": worst,
        "lmpc_fallbacks": fallbacks,
        "restarts": restarts,
        "soc_relaxed": relaxed,
        "batch_fallbacks": batch_fallbacks,
        "batch_cached": cached,
        "qp_fallbacks": qp_fallbacks,
        "drives": drives,
    }


def day_quality_of(day: DayResult, cfg: RunConfig) -> dict[str, Any]:
    """:func:`day_quality` with the run config's step, arrival tolerance and battery."""
    return day_quality(
        day,
        dt=cfg.level0.dt,
        node_tolerance=cfg.level0.node_tolerance,
        charge_rate=cfg.world.charge_rate,
        battery=cfg.world.battery,
    )


_SUMMED = (
    "arrivals_checked",
    "arrivals_below",
    "arrivals_below_alpha_above",
    "arrivals_below_beyond_tol",
    "lmpc_fallbacks",
    "restarts",
    "soc_relaxed",
    "batch_fallbacks",
    "batch_cached",
    "qp_fallbacks",
)


def run_quality(days: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """A run's Level 0 totals over its day records (in day order): the summed counts, the
    largest shortfall, and the repeated traversals paired across days."""
    out: dict[str, Any] = dict.fromkeys(_SUMMED, 0)
    out["worst_shortfall"] = 0.0
    last: dict[tuple[int, int, int, int], tuple[float, float, float]] = {}
    pairs = rises = same = same_rises = 0
    for d in days:
        for k in _SUMMED:
            out[k] += int(d.get(k, 0))  # the batch_* and qp_fallbacks: 0 on days before them
        out["worst_shortfall"] = max(out["worst_shortfall"], float(d["worst_shortfall"]))
        dt = float(d["dt"])
        for veh, pred, a, b, t, alpha, soc_ref in d["drives"]:
            key = (int(veh), int(pred), int(a), int(b))
            if key in last:
                t0, a0, s0 = last[key]
                rose = t > t0 + dt + 1e-9
                pairs += 1
                rises += rose
                if a0 == alpha and abs(s0 - soc_ref) < 1e-9:
                    same += 1
                    same_rises += rose
            last[key] = (t, alpha, soc_ref)
    out.update(
        repeated_traversals=pairs,
        time_rises=rises,
        repeated_same_model=same,
        time_rises_same_model=same_rises,
    )
    return out
