"""Statistics of a study: the paper's 20-day experiment on many worlds × P_E × re-planning mode.

One world is an anecdote (``sim.findings`` checks the paper's story on one); a study runs
many generated worlds (seeds) per P_E and mode and reports each finding as a rate with a
95 % interval, the means per day with a 95 % band, and the paper's comparisons as paired
tests (the same world under two settings), so a difference between settings is not a
difference between worlds. The criteria are those of :mod:`sim.findings`, imported, never
restated. Two failures are counted, as there: ``fail`` (and ``safe``) is the paper's "out of
charge"; ``failures`` (the first failure day, the failure rate) are any of the engine's: out
of charge, late or not back at the depot.

Pure functions of :class:`StudyRun` rows (numpy and scipy only, no database); the output is
plain JSON data (dicts, lists, str, int, float, None; no NaN, no numpy scalars), equal to
itself after ``json.loads(json.dumps(...))``. Dict keys that are P_E values are strings
formatted by :func:`pe_key` ("0.95"), days as keys are strings too ("8"). Layout of
:func:`analyse`::

    {"fail_by": 14, "fast_days": [2, 7], "max_fail_rate": 0.05 | None,
     "p_e": ["0.5", "0.95"], "replan": ["never", "on_divergence"],
     "populations": {"all": {            # "all" first, then "conditioned", then any other
        "n_worlds": 30,                  # distinct seeds in the population
        "cells": {"0.5": {"never": CELL, "on_divergence": CELL}, "0.95": {...}},
        "comparisons": {                 # paired by world; {} where nothing to compare
            "fail": {"never": {"x": "0.5", "y": "0.95", "n", "x_only", "y_only", "p"}},
            "fast": {"never": {"x": "0.5", "y": "0.95", "n", "mean_x", "mean_y",
                               "mean_diff", "statistic", "p", "fast": RATE}},
            "ondiv": {"0.5": {"x": "on_divergence", "y": "never", "n", "mean_x", ...,
                              "ondiv": RATE}}},
        "recommendation": {"never": {"p_e": 0.8 | None, "customers_served", "fail_hi",
                                     "statement"}}}}}   # {} without max_fail_rate

    CELL = {"p_e": 0.5, "replan": "never", "n_worlds": 30,
            "d1": RATE, "rise": RATE, "safe": RATE, "fail": RATE,
            "served_per_day": [BAND per day], "planned_per_day": [BAND per day],
            "customers_served": BAND, "served_day_mean": BAND,
            "first_failure_day": {"days": {"8": 3, "12": 1}, "none": 26},
            "fail_rate": CRATE, "worlds_failing": RATE}
    RATE = {"k", "n", "rate" (None if n == 0), "lo", "hi"}   # Wilson 95 %
    CRATE = RATE + {"n_worlds", "design_effect", "n_effective"}  # Wilson at n / deff
    BAND = {"mean", "lo", "hi", "n"}                          # Student-t 95 %
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

from sim.findings import (
    FAIL_BY,
    FAST_DAYS,
    PE_FAST,
    PE_SLOW,
    RunOutline,
    common_days,
    day1_ok,
    early_planned,
    fails_by,
    faster,
    fewer_failures,
    rises,
    safe,
)

Z95 = float(sps.norm.ppf(0.975))  # two-sided 95 % normal quantile, 1.959964
POPULATIONS = ("all", "conditioned")  # the headline first, then the resampled worlds
REPLANS = ("never", "on_divergence")


@dataclass(frozen=True)
class StudyRun:
    """One run of a study: a world (seed) under one P_E and re-planning mode."""

    seed: int
    p_e: float
    replan: str  # "never" | "on_divergence"
    population: str  # "all" | "conditioned"
    outline: RunOutline  # planned, day1, strands, failures, served per day
    n_vehicles: int
    wall_s: float = 0.0


def pe_key(p_e: float) -> str:
    """A P_E as a JSON key: shortest general format, "0.95", "0.5"."""
    return f"{p_e:g}"


def wilson(k: float, n: float, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of k successes in n: stays in [0, 1] and is not empty at k = 0
    or k = n, unlike the normal interval. n == 0 says nothing: (0.0, 1.0). Effective
    (non-integer) counts are allowed (:func:`clustered_rate`)."""
    if n == 0:
        return 0.0, 1.0
    if not 0 <= k <= n:
        raise ValueError(f"wilson: k = {k} outside 0..{n}")
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    lo = 0.0 if k == 0 else max(0.0, centre - half)  # exact ends, not a rounding off them
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def rate(k: int, n: int) -> dict[str, Any]:
    """k of n as a RATE: the fraction (None if n == 0) and its Wilson interval."""
    lo, hi = wilson(k, n)
    return {"k": int(k), "n": int(n), "rate": k / n if n else None, "lo": lo, "hi": hi}


def clustered_rate(failed: Sequence[int], trials: Sequence[int]) -> dict[str, Any]:
    """A rate of events over trials that cluster by world (failed vehicle-days: a world whose
    priors are wrong fails often): the pooled fraction Σk/Σn, with the Wilson interval at the
    *effective* number of trials Σn / deff. The design effect deff is the ratio estimator's
    variance between worlds (linearised, with k/(k−1) for k worlds) over the binomial
    variance p(1−p)/Σn, floored at 1: never narrower than if the trials were independent;
    1 when it cannot be estimated (fewer than two worlds, p = 0 or 1)."""
    if len(failed) != len(trials):
        raise ValueError(f"clustered_rate: {len(failed)} counts against {len(trials)} totals")
    k, n, worlds = int(sum(failed)), int(sum(trials)), len(trials)
    if n == 0:
        return {**rate(0, 0), "n_worlds": worlds, "design_effect": 1.0, "n_effective": 0.0}
    p = k / n
    deff = 1.0
    if worlds >= 2 and 0 < p < 1:
        resid = np.asarray(failed, dtype=float) - p * np.asarray(trials, dtype=float)
        var_between = worlds / (worlds - 1) * float(resid @ resid) / n**2
        deff = max(1.0, var_between / (p * (1 - p) / n))
    n_eff = n / deff
    lo, hi = wilson(p * n_eff, n_eff)
    return {"k": k, "n": n, "rate": p, "lo": lo, "hi": hi, "n_worlds": worlds,
            "design_effect": deff, "n_effective": n_eff}  # fmt: skip


def _decided_rate(decisions: Iterable[bool | None]) -> dict[str, Any]:
    """The RATE of True among the decided (a None is not a pass nor a fail: not counted)."""
    decided = [d for d in decisions if d is not None]
    return rate(sum(decided), len(decided))


def mean_band(values: Sequence[float]) -> dict[str, Any]:
    """Mean with a 95 % Student-t interval (worlds are few, their spread unknown): n == 1
    gives a zero-width band, n == 0 all None."""
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n == 0:
        return {"mean": None, "lo": None, "hi": None, "n": 0}
    mean = float(x.mean())
    if n == 1:
        return {"mean": mean, "lo": mean, "hi": mean, "n": 1}
    half = float(sps.t.ppf(0.975, n - 1) * x.std(ddof=1) / math.sqrt(n))
    return {"mean": mean, "lo": mean - half, "hi": mean + half, "n": n}


def exact_paired_binary(x: list[bool], y: list[bool]) -> dict[str, Any]:
    """Exact McNemar test of one yes/no outcome on the same worlds under two settings: only
    the discordant worlds inform, and under no difference each is x-only with chance ½
    (two-sided binomial test). No discordant world: p = 1.0."""
    if len(x) != len(y):
        raise ValueError(f"exact_paired_binary: {len(x)} against {len(y)} worlds")
    b = sum(1 for u, v in zip(x, y, strict=True) if u and not v)
    c = sum(1 for u, v in zip(x, y, strict=True) if v and not u)
    p = float(sps.binomtest(b, b + c, 0.5).pvalue) if b + c else 1.0
    return {"n": len(x), "x_only": b, "y_only": c, "p": min(p, 1.0)}


def paired_test(x: Sequence[float], y: Sequence[float]) -> dict[str, Any]:
    """Wilcoxon signed-rank test (two-sided) of paired numbers: counts per world are skewed
    and tied, so no normality is assumed. Zero differences are dropped (scipy's "wilcox");
    scipy's method "auto" is exact, or an exhaustive permutation with ties, for small n. All
    differences zero: p = 1.0, statistic None; no pair: p None."""
    if len(x) != len(y):
        raise ValueError(f"paired_test: {len(x)} against {len(y)} worlds")
    n = len(x)
    if n == 0:
        return {"n": 0, "mean_x": None, "mean_y": None, "mean_diff": None,
                "statistic": None, "p": None}  # fmt: skip
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    out: dict[str, Any] = {
        "n": n,
        "mean_x": float(xa.mean()),
        "mean_y": float(ya.mean()),
        "mean_diff": float((xa - ya).mean()),
    }
    if not np.any(xa != ya):
        return {**out, "statistic": None, "p": 1.0}
    res = sps.wilcoxon(xa, ya, alternative="two-sided")
    return {**out, "statistic": float(res.statistic), "p": min(float(res.pvalue), 1.0)}


def _ordered(values: Iterable[str], first: Sequence[str]) -> list[str]:
    """The known names in their order, then any other sorted."""
    vs = set(values)
    return [v for v in first if v in vs] + sorted(vs - set(first))


def _days_band(rows: Sequence[Sequence[int]]) -> list[dict[str, Any]]:
    """Per day, the BAND across the runs that have that day."""
    days = max((len(r) for r in rows), default=0)
    return [mean_band([r[d] for r in rows if len(r) > d]) for d in range(days)]


def _cell(p_e: float, replan: str, runs: Sequence[StudyRun]) -> dict[str, Any]:
    """The statistics of one (population, P_E, mode) over its worlds."""
    outs = [r.outline for r in runs]
    for r in runs:
        if any(f > r.n_vehicles for f in r.outline.failures):
            raise ValueError(f"seed {r.seed}: more failures a day than {r.n_vehicles} vehicles")
    served = [o.served for o in outs if len(o.served)]  # runs without served counts: none
    firsts = Counter(o.first_failure for o in outs)
    return {
        "p_e": float(p_e),
        "replan": replan,
        "n_worlds": len(runs),
        "d1": _decided_rate(day1_ok(o) for o in outs),
        "rise": _decided_rate(rises(o) for o in outs),
        "safe": _decided_rate(safe(o) for o in outs),
        "fail": _decided_rate(fails_by(o, FAIL_BY) for o in outs),
        "served_per_day": _days_band(served),
        "planned_per_day": _days_band([o.planned for o in outs]),
        "customers_served": mean_band([sum(s) for s in served]),
        "served_day_mean": mean_band([sum(s) / len(s) for s in served]),
        "first_failure_day": {
            "days": {str(d): firsts[d] for d in sorted(d for d in firsts if d is not None)},
            "none": firsts[None],
        },
        "fail_rate": clustered_rate(
            [sum(o.failures) for o in outs], [r.n_vehicles * len(r.outline.failures) for r in runs]
        ),
        "worlds_failing": rate(sum(1 for o in outs if any(o.failures)), len(outs)),
    }


Cells = dict[tuple[str, str], dict[int, StudyRun]]  # (P_E key, mode) → seed → run


def _pairs(cells: Cells, x: tuple[str, str], y: tuple[str, str]) -> list[tuple[RunOutline, ...]]:
    """(x, y) outlines of the worlds that have both runs, by seed."""
    common = sorted(cells[x].keys() & cells[y].keys())
    return [(cells[x][s].outline, cells[y][s].outline) for s in common]


def _comparisons(cells: Cells, modes: Sequence[str], pes: Sequence[str]) -> dict[str, Any]:
    """The paper's comparisons, paired by world: ``fail`` and ``fast`` (P_E 0.5 against
    0.95, per mode), ``ondiv`` (on_divergence against never, per P_E)."""
    fast_k, slow_k = pe_key(PE_FAST), pe_key(PE_SLOW)
    out: dict[str, Any] = {"fail": {}, "fast": {}, "ondiv": {}}
    for mode in modes:
        x, y = (fast_k, mode), (slow_k, mode)
        if x not in cells or y not in cells:
            continue
        pairs = _pairs(cells, x, y)
        fails = [(fails_by(b), fails_by(a)) for b, a in pairs]
        decided = [(u, v) for u, v in fails if u is not None and v is not None]
        out["fail"][mode] = {
            "x": fast_k,
            "y": slow_k,
            **exact_paired_binary([u for u, _ in decided], [v for _, v in decided]),
        }
        early = [(early_planned(b), early_planned(a)) for b, a in pairs]
        sums = [(u, v) for u, v in early if u is not None and v is not None]  # faster() decided
        out["fast"][mode] = {
            "x": fast_k,
            "y": slow_k,
            **paired_test([u for u, _ in sums], [v for _, v in sums]),
            "fast": _decided_rate(faster(b, a) for b, a in pairs),
        }
    if "on_divergence" in modes and "never" in modes:
        for pe in pes:
            x, y = (pe, "on_divergence"), (pe, "never")
            if x not in cells or y not in cells:
                continue
            pairs = _pairs(cells, x, y)
            spans = [(d, b, common_days(d, b)) for d, b in pairs]  # over the days both ran
            counts = [(sum(d.failures[:m]), sum(b.failures[:m])) for d, b, m in spans]
            out["ondiv"][pe] = {
                "x": "on_divergence",
                "y": "never",
                **paired_test([c[0] for c in counts], [c[1] for c in counts]),
                "ondiv": _decided_rate(fewer_failures(d, b) for d, b in pairs),
            }
    return out


def _recommend(cells: dict[str, dict[str, Any]], mode: str, limit: float) -> dict[str, Any]:
    """The P_E serving the most customers among those whose failed vehicle-days stay at or
    under ``limit`` at 95 % confidence (the Wilson upper bound, not the point rate: few
    worlds must not pass for safe). Ties go to the lower bound, then the higher P_E."""
    rows = [(c["p_e"], c) for by_mode in cells.values() for m, c in by_mode.items() if m == mode]
    ok = [(p, c) for p, c in rows if c["fail_rate"]["hi"] <= limit]
    if not ok:
        p, c = min(rows, key=lambda r: (r[1]["fail_rate"]["hi"], -r[0]))
        hi = c["fail_rate"]["hi"]
        return {
            "p_e": None,
            "customers_served": None,
            "fail_hi": None,
            "statement": f"{mode}: no P_E in the study keeps failed vehicle-days at or under "
            f"{limit:g} at 95 % confidence (lowest upper bound: {hi:.3g} at P_E {pe_key(p)})",
        }

    def served(c: dict[str, Any]) -> float:
        mean = c["customers_served"]["mean"]
        return -math.inf if mean is None else mean

    p, c = max(ok, key=lambda r: (served(r[1]), -r[1]["fail_rate"]["hi"], r[0]))
    mean, hi = c["customers_served"]["mean"], c["fail_rate"]["hi"]
    shown = "–" if mean is None else f"{mean:.1f}"
    return {
        "p_e": p,
        "customers_served": mean,
        "fail_hi": hi,
        "statement": f"{mode}: P_E {pe_key(p)} serves the most customers ({shown} per run, "
        f"mean of {_worlds(c['customers_served']['n'])}) with failed vehicle-days at or under "
        f"{limit:g} at 95 % confidence (upper bound {hi:.3g}; {len(ok)} of {len(rows)} P_E "
        "stay under it)",
    }


def analyse(runs: Sequence[StudyRun], *, max_fail_rate: float | None = None) -> dict[str, Any]:
    """The study's statistics (layout in the module docstring).

    ``fail_rate`` is the fraction of vehicle-days that failed, its interval on the world as
    the unit (:func:`clustered_rate`: Wilson at the effective number of vehicle-days, with
    its design effect beside it), since failures cluster within worlds; ``worlds_failing``,
    the rate of worlds with at least one failed vehicle-day, is the other world-level view.
    The recommendation per population and mode (with ``max_fail_rate``) uses
    ``fail_rate``'s upper bound.
    """
    if max_fail_rate is not None and not 0.0 <= max_fail_rate <= 1.0:
        raise ValueError(f"max_fail_rate {max_fail_rate} is not a rate in [0, 1]")
    pe_of: dict[str, float] = {}
    grouped: dict[str, Cells] = defaultdict(lambda: defaultdict(dict))
    for r in runs:
        key = pe_key(r.p_e)
        if pe_of.setdefault(key, r.p_e) != r.p_e:
            raise ValueError(f"P_E {pe_of[key]!r} and {r.p_e!r} are both {key!r} as a key")
        cell = grouped[r.population][key, r.replan]
        if r.seed in cell:
            raise ValueError(f"seed {r.seed} twice at P_E {key} {r.replan} in {r.population}")
        cell[r.seed] = r
    pes = sorted(pe_of, key=pe_of.__getitem__)
    modes_all = _ordered({r.replan for r in runs}, REPLANS)
    populations: dict[str, Any] = {}
    for pop in _ordered(grouped, POPULATIONS):
        cells = grouped[pop]
        modes = [m for m in modes_all if any(k[1] == m for k in cells)]
        table: dict[str, dict[str, Any]] = {}
        for pe in pes:  # runs by seed: the same sums whatever order they came in
            by_mode = {m: _cell(pe_of[pe], m, [cells[pe, m][s] for s in sorted(cells[pe, m])])
                       for m in modes if (pe, m) in cells}  # fmt: skip
            if by_mode:
                table[pe] = by_mode
        populations[pop] = {
            "n_worlds": len({s for c in cells.values() for s in c}),
            "cells": table,
            "comparisons": _comparisons(cells, modes, pes),
            "recommendation": {}
            if max_fail_rate is None
            else {m: _recommend(table, m, max_fail_rate) for m in modes},
        }
    return {
        "fail_by": FAIL_BY,
        "fast_days": list(FAST_DAYS),
        "max_fail_rate": max_fail_rate,
        "p_e": pes,
        "replan": modes_all,
        "populations": populations,
    }


def _band(b: dict[str, Any], fmt: str = ".1f") -> str:
    if b["mean"] is None:
        return "–"
    return f"{b['mean']:{fmt}} [{b['lo']:{fmt}}, {b['hi']:{fmt}}]"


def _pct(r: dict[str, Any], digits: int = 0) -> str:
    if r["rate"] is None:
        return "– (none decided)"
    f = f".{digits}f"
    return f"{100 * r['rate']:{f}} % [{100 * r['lo']:{f}}, {100 * r['hi']:{f}}]"


def _p(p: float | None) -> str:
    return "–" if p is None else f"{p:.2g}"


def _worlds(n: int) -> str:
    return f"{n} world" if n == 1 else f"{n} worlds"


def _num(x: float | None, fmt: str = ".1f") -> str:
    return "–" if x is None else f"{x:{fmt}}"


def summary_lines(stats: dict[str, Any]) -> list[str]:
    """A compact report of :func:`analyse`'s output, for the CLI: per population its cells,
    the paired comparisons with p-values and worlds, and the recommendations."""
    fail_by = stats["fail_by"]
    lo, hi = stats["fast_days"]
    lines: list[str] = []
    for pop, ps in stats["populations"].items():
        lines.append(f"population {pop}: {_worlds(ps['n_worlds'])}")
        for pe, by_mode in ps["cells"].items():
            for mode, c in by_mode.items():
                lines.append(
                    f"  P_E {pe} {mode}: {_worlds(c['n_worlds'])}, served/day "
                    f"{_band(c['served_day_mean'])}, fail ≤{fail_by} d {_pct(c['fail'])}, "
                    f"failed vehicle-days {_pct(c['fail_rate'], 1)} (design effect "
                    f"{c['fail_rate']['design_effect']:.1f})"
                )
        comp = ps["comparisons"]
        if any(comp.values()):
            lines.append("  paired by world:")
        for mode, t in comp["fail"].items():
            lines.append(
                f"    out of charge ≤{fail_by} d, P_E {t['x']} vs {t['y']}, {mode}: only at "
                f"{t['x']} in {_worlds(t['x_only'])}, only at {t['y']} in {t['y_only']}; "
                f"p = {_p(t['p'])} (exact McNemar, {_worlds(t['n'])})"
            )
        for mode, t in comp["fast"].items():
            lines.append(
                f"    Σ planned days {lo}–{hi}, P_E {t['x']} vs {t['y']}, {mode}: "
                f"{_num(t['mean_x'])} vs {_num(t['mean_y'])}; p = {_p(t['p'])} (Wilcoxon, "
                f"{_worlds(t['n'])}); {t['x']} faster in {_pct(t['fast'])}"
            )
        for pe, t in comp["ondiv"].items():
            lines.append(
                f"    failed vehicle-days per world, P_E {pe}, {t['x']} vs {t['y']}: "
                f"{_num(t['mean_x'], '.2f')} vs {_num(t['mean_y'], '.2f')}; p = {_p(t['p'])} "
                f"(Wilcoxon, {_worlds(t['n'])}); fewer with {t['x']} in {_pct(t['ondiv'])}"
            )
        for rec in ps["recommendation"].values():
            lines.append(f"  recommendation, {rec['statement']}")
    return lines
