"""Equivalence of two studies: paired by world, a 95 % interval per metric, TOST at a margin.

Two populations of runs (two machines, BLAS kernels, versions or solver settings) are
*equivalent* when, for every metric a user reads, the mean paired difference lies within a
margin declared in advance: the two one-sided tests (TOST, Schuirmann 1987) both reject at
α = 0.05, i.e. the 90 % interval of the mean difference lies inside ±margin. A 20-day run is
chaotic, so run-for-run identity is no test across machines; this is.

**The world is the independent unit.** Cells (seed, P_E, re-plan mode) are paired across the
studies; a world's cells share its customers, distances and α ranges, so they are not
independent: per metric, each world's difference is the mean of its cells' differences, and
the interval is Student's t over worlds (never over cells or vehicle-days pooled).

Pure functions of plain rows (the study table of ``app.studies.study_table``, from
study.json, study.csv or the database); the output is plain JSON data.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

from sim.findings import FAIL_BY, FAST_DAYS

ALPHA = 0.05  # TOST's level: each one-sided test at 5 %, the 90 % interval inside ±margin
POWER = 0.8  # for the detectable difference reported beside each metric
CELL_KEY = ("population", "seed", "p_e", "replan")

Row = Mapping[str, Any]


def _served_per_day(r: Row) -> float | None:
    s = r["served_per_day"]
    return sum(s) / len(s) if s else None


def _failed_vehicle_days(r: Row) -> float | None:
    f, n = r["failures_per_day"], r.get("n_vehicles")
    return 100.0 * sum(f) / (n * len(f)) if f and n else None


def _out_of_charge_by(r: Row) -> float | None:
    s = r["strands_per_day"]
    if len(s) < FAIL_BY and not any(s):
        return None  # too short to decide, as sim.findings.fails_by
    return 100.0 * any(s[:FAIL_BY])


def _first_failure_day(r: Row) -> float | None:
    f = r["failures_per_day"]
    if not f:
        return None
    return float(next((i + 1 for i, x in enumerate(f) if x), len(f) + 1))


def _planned_early(r: Row) -> float | None:
    lo, hi = FAST_DAYS
    p = r["planned_per_day"]
    return float(sum(p[lo - 1 : hi])) if len(p) >= hi else None


def _level0(field: str) -> Callable[[Row], float | None]:
    def value(r: Row) -> float | None:
        q = r.get("level0")
        return None if q is None else float(q[field])

    return value


@dataclass(frozen=True)
class Metric:
    """One number per run, its unit, its default margin and why that margin."""

    name: str
    label: str
    unit: str
    margin: float
    reason: str
    value: Callable[[Row], float | None]


METRICS: tuple[Metric, ...] = (
    Metric("served_per_day", "customers served per day (run mean)", "customers/day", 0.25,
           "a quarter of one customer a day: ~2 % of the ~12–16 a paper day serves, below "
           "what a user reading Fig. 3 can tell apart", _served_per_day),
    Metric("failed_vehicle_days", "failed vehicle-days", "% points", 1.0,
           "one point of vehicle-days: at 2 vehicles × 20 days, 0.4 of one failed "
           "vehicle-day per run", _failed_vehicle_days),
    Metric("out_of_charge_14", f"worlds out of charge within {FAIL_BY} days", "% points",
           10.0, "the paper's failure finding as a rate: 10 points is 5 of 50 worlds, the "
           "resolution a 50-world study has for a yes/no outcome", _out_of_charge_by),
    Metric("first_failure_day", "first failure day (none: days + 1)", "days", 1.0,
           "one day: the paper reports the failure day (day 7–8) to the day",
           _first_failure_day),
    Metric("planned_days_2_7", f"customers planned on days {FAST_DAYS[0]}–{FAST_DAYS[1]}",
           "customers", 1.5, "the faster-rise finding's sum over 6 days at the served "
           "margin's 0.25 a day", _planned_early),
    Metric("level0_below_soc_ref", "arrivals below SOC_ref beyond tolerance", "per run",
           0.5, "Level 0 keeps SOC_ref (0 on the paper runs measured): half an arrival per "
           "run", _level0("arrivals_below_beyond_tol")),
    Metric("level0_time_rises", "time rises > 1 step with α̂ unchanged", "per run", 0.5,
           "the safe set forbids them (0 measured): half a traversal per run",
           _level0("time_rises_same_model")),
    Metric("level0_lmpc_fallbacks", "LMPC fallbacks", "per run", 1.0,
           "one control step per run on the shifted batch plan instead of the LMPC",
           _level0("lmpc_fallbacks")),
)  # fmt: skip
METRIC_NAMES = tuple(m.name for m in METRICS)


def paired_interval(d: Sequence[float], margin: float, alpha: float = ALPHA) -> dict[str, Any]:
    """Mean of per-world differences ``d``, its 95 % Student-t interval, the TOST p-value at
    ±``margin`` and the smallest true difference a two-sided paired t test at 5 % detects
    with 80 % power at this spread. Fewer than two worlds decide nothing (``equivalent``
    None); all differences equal: a zero-width interval, TOST decided by the mean alone."""
    x = np.asarray(d, dtype=float)
    n = int(x.size)
    out: dict[str, Any] = {"n_worlds": n, "margin": margin}
    if n < 2:
        return {**out, "mean": float(x.mean()) if n else None, "sd": None, "lo": None,
                "hi": None, "lo90": None, "hi90": None, "p_tost": None, "equivalent": None,
                "different": None, "detectable": None}  # fmt: skip
    mean, sd = float(x.mean()), float(x.std(ddof=1))
    se = sd / math.sqrt(n)
    t95 = float(sps.t.ppf(0.975, n - 1))
    t90 = float(sps.t.ppf(1 - alpha, n - 1))
    if se == 0.0:
        p_tost = 0.0 if abs(mean) < margin else 1.0
    else:
        p_lo = float(sps.t.sf((mean + margin) / se, n - 1))  # H0: diff ≤ −margin
        p_hi = float(sps.t.cdf((mean - margin) / se, n - 1))  # H0: diff ≥ +margin
        p_tost = max(p_lo, p_hi)
    return {
        **out,
        "mean": mean,
        "sd": sd,
        "lo": mean - t95 * se,
        "hi": mean + t95 * se,
        "lo90": mean - t90 * se,
        "hi90": mean + t90 * se,
        "p_tost": p_tost,
        "equivalent": p_tost < alpha,
        "different": not (mean - t95 * se <= 0.0 <= mean + t95 * se),
        "detectable": (t95 + float(sps.t.ppf(POWER, n - 1))) * se,
    }


def _key(row: Row, fields: Sequence[str]) -> tuple[Any, ...]:
    return tuple(float(row[f]) if f == "p_e" else row[f] for f in fields)


def pair_rows(a: Sequence[Row], b: Sequence[Row], key: Sequence[str] = CELL_KEY) -> dict[str, Any]:
    """Cells of A and B matched on ``key``: the pairs of succeeded runs, and every cell that
    is not in a pair, with why (only in one study, or its run there did not succeed)."""

    def index(rows: Sequence[Row], name: str) -> dict[tuple[Any, ...], Row]:
        out: dict[tuple[Any, ...], Row] = {}
        for r in rows:
            k = _key(r, key)
            if k in out:
                raise ValueError(f"study {name}: cell {dict(zip(key, k, strict=True))} twice")
            out[k] = r
        return out

    ia, ib = index(a, "A"), index(b, "B")
    pairs, unpaired = [], []
    for k in sorted(ia.keys() | ib.keys(), key=repr):
        cell = dict(zip(key, k, strict=True))
        ra, rb = ia.get(k), ib.get(k)
        if ra is None or rb is None:
            unpaired.append({**cell, "why": f"only in {'A' if rb is None else 'B'}"})
            continue
        bad = [f"{n} {r.get('status')}" for n, r in (("A", ra), ("B", rb))
               if r.get("status", "succeeded") != "succeeded"]  # fmt: skip
        if bad:
            unpaired.append({**cell, "why": "unfinished: " + ", ".join(bad)})
        else:
            pairs.append((ra, rb))
    return {"pairs": pairs, "unpaired": unpaired}


def compare(
    a: Sequence[Row],
    b: Sequence[Row],
    *,
    margins: Mapping[str, float] | None = None,
    key: Sequence[str] = CELL_KEY,
    alpha: float = ALPHA,
) -> dict[str, Any]:
    """Every metric of :data:`METRICS` over the paired cells of A and B (A − B).

    ``margins`` overrides the default margins by metric name. The verdict is ``equivalent``
    only if every metric is: a metric that cannot be decided (fewer than two worlds with a
    value in both studies) makes the whole comparison not equivalent, and says so. A metric
    that no run is long enough to have (``out_of_charge_14`` on 2-day runs) is not
    applicable: reported, and left out of the verdict."""
    margins = dict(margins or {})
    unknown = set(margins) - set(METRIC_NAMES)
    if unknown:
        raise ValueError(f"unknown metric {sorted(unknown)[0]!r}; known: {', '.join(METRIC_NAMES)}")
    for name, given in margins.items():
        if not (given > 0 and math.isfinite(given)):
            raise ValueError(f"margin of {name} must be a positive number, not {given!r}")
    matched = pair_rows(a, b, key)
    pairs = matched["pairs"]
    metrics: dict[str, Any] = {}
    for m in METRICS:
        per_world: dict[Any, list[float]] = defaultdict(list)
        groups: dict[str, list[float]] = defaultdict(list)
        missing = 0
        for ra, rb in pairs:
            va, vb = m.value(ra), m.value(rb)
            if va is None or vb is None:
                missing += 1
                continue
            per_world[ra["seed"]].append(va - vb)
            groups[f"P_E {float(ra['p_e']):g} {ra['replan']}"].append(va - vb)
        d = [sum(v) / len(v) for _, v in sorted(per_world.items())]
        margin = float(margins.get(m.name, m.margin))
        metrics[m.name] = {
            "label": m.label,
            "unit": m.unit,
            "reason": m.reason,
            "default_margin": m.margin,
            "cells": sum(len(v) for v in per_world.values()),
            "cells_without_value": missing,
            **paired_interval(d, margin, alpha),
            "by_cell_group": {
                g: {"n": len(v), "mean": sum(v) / len(v)} for g, v in sorted(groups.items())
            },
        }
        # no pair has a value (runs too short for it): not applicable, not undecided
        metrics[m.name]["applicable"] = bool(per_world) or not missing
    undecided = [n for n, s in metrics.items() if s["equivalent"] is None and s["applicable"]]
    failing = [n for n, s in metrics.items() if s["equivalent"] is False]
    return {
        "alpha": alpha,
        "pair_key": list(key),
        "n_pairs": len(pairs),
        "n_worlds": len({ra["seed"] for ra, _ in pairs}),
        "unpaired": matched["unpaired"],
        "metrics": metrics,
        "equivalent": not undecided and not failing,
        "not_equivalent_on": failing,
        "undecided": undecided,
    }


def _fmt(x: float | None, digits: int = 3) -> str:
    return "–" if x is None else f"{x:.{digits}g}"


def summary_lines(res: Mapping[str, Any], name_a: str = "A", name_b: str = "B") -> list[str]:
    """The comparison as a table for the terminal, then the unpaired cells and the verdict."""
    lines = [
        f"{name_a} − {name_b}: {res['n_pairs']} paired cells over {res['n_worlds']} worlds "
        f"(TOST at α = {res['alpha']:g}: equivalent if the 90 % interval lies within ±margin)",
        f"{'metric':<42} {'mean Δ':>9} {'95 % interval':>21} {'margin':>7} {'p TOST':>8} "
        f"{'detect.':>8}  verdict",
    ]
    for s in res["metrics"].values():
        ci = "–" if s["lo"] is None else f"[{_fmt(s['lo'])}, {_fmt(s['hi'])}]"
        verdict = {True: "equivalent", False: "NOT equivalent", None: "undecided"}[s["equivalent"]]
        if s["different"]:
            verdict += ", differs"
        if not s["applicable"]:
            verdict = "n/a (runs too short)"
        lines.append(
            f"{s['label'][:42]:<42} {_fmt(s['mean']):>9} {ci:>21} ±{_fmt(s['margin']):>6} "
            f"{_fmt(s['p_tost'], 2):>8} {_fmt(s['detectable'], 2):>8}  {verdict}"
        )
    for u in res["unpaired"][:10]:
        cell = ", ".join(f"{k} {u[k]}" for k in res["pair_key"])
        lines.append(f"unpaired: {cell}: {u['why']}")
    if len(res["unpaired"]) > 10:
        lines.append(f"unpaired: … {len(res['unpaired']) - 10} more (compare.json)")
    if res["equivalent"]:
        lines.append("verdict: EQUIVALENT on every metric")
    else:
        why = [*res["not_equivalent_on"], *(f"{n} (undecided)" for n in res["undecided"])]
        lines.append("verdict: NOT EQUIVALENT on " + ", ".join(why))
    return lines
