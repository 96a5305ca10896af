"""Ties in eq. (pe): edge times arrive on the dt = 0.1 s grid, so equal samples are common.

Two equal samples (M = m) collapse eq. (pe)'s support to the point m. Its coverage proof
(planners.bounds) needs a continuous law; a controller's edge time is a whole number of
steps. Measured two ways:

1. Monte Carlo: times X = dt·ceil(U(a, b)/dt) (an arrival rounded up to the step that
   crosses the node), a random grid offset, width b − a from 0.5 to 20 steps; coverage
   P(b̂ ≥ max X) of the upper time bound, against P_E.
2. Real data (``--db``, a hierctl database): for every run and edge, each prefix of ≥ 2
   own samples, whether the next day's sample exceeds the bound the prefix gives, with the
   prefix tied (all samples equal) or spread.

Run: .venv/bin/python -m bench.pe_ties [--db PATH]   (writes section `pe_ties`)
"""

from __future__ import annotations

import argparse
import collections
import json
import sqlite3

import numpy as np

from bench._report import machine_line, write_section
from planners.bounds import pe_bounds_from_stats

DT = 0.1
WIDTHS = (0.5, 1.0, 2.0, 5.0, 20.0)  # in steps
COUNTS = (2, 3, 5, 10, 20)
P_ES = (0.5, 0.95)
REPS = 20_000


def monte_carlo(seed: int = 0) -> list[str]:
    rng = np.random.default_rng(seed)
    head = " | ".join(f"n = {n}" for n in COUNTS)
    lines = [
        "### Monte Carlo: coverage P(b̂ ≥ max X) of times on the 0.1 s grid",
        "",
        f"X = dt·⌈U(a, b)/dt⌉, a uniform over one step, {REPS} draws per cell; each cell "
        "coverage (share of ties among the samples).",
        "",
        f"| P_E | width (steps) | {head} |",
        "|---|---|" + "---|" * len(COUNTS),
    ]
    for p_e in P_ES:
        for w in WIDTHS:
            cells = []
            for n in COUNTS:
                a = 50.0 + rng.uniform(0.0, DT, REPS)
                b = a + w * DT
                x = DT * np.ceil(rng.uniform(a[:, None], b[:, None], (REPS, n)) / DT)
                top = DT * np.ceil(b / DT)  # the largest time the law can give
                _lo, hi = pe_bounds_from_stats(n, x.min(1), x.max(1), p_e, 0.0, 1e9)
                cover = float(np.mean(hi >= top - 1e-9))
                ties = float(np.mean(x.max(1) - x.min(1) < 1e-9))
                cells.append(f"{cover:.3f} ({ties:.2f})")
            lines.append(f"| {p_e} | {w:g} | " + " | ".join(cells) + " |")
            print(p_e, w, cells)
    return lines


def real_data(db: str) -> list[str]:
    con = sqlite3.connect(db)
    p_e = {r[0]: json.loads(r[1])["p_e"] for r in con.execute("SELECT id, config FROM runs")}
    seq: dict[tuple[int, int, int], list[tuple[float, float]]] = collections.defaultdict(list)
    rows = con.execute(
        "SELECT run_id, i, j, time, energy FROM edge_observations WHERE NOT inherited "
        "ORDER BY run_id, i, j, day, id"
    )
    for run, i, j, t, e in rows:
        seq[(run, i, j)].append((t, e))
    tally: collections.Counter = collections.Counter()
    for (run, _, _), xs in seq.items():
        for q, name in ((0, "time"), (1, "energy")):
            for n in range(2, len(xs)):
                prefix = [x[q] for x in xs[:n]]
                m, big_m = min(prefix), max(prefix)
                _, hi = pe_bounds_from_stats(n, m, big_m, p_e[run], 0.0, 1e9)  # unclipped
                key = (name, p_e[run], "tied" if big_m - m < 1e-9 else "spread")
                tally[(*key, "n")] += 1
                tally[(*key, "over")] += xs[n][q] > float(hi) + 1e-9
    lines = [
        "### Real data: the next day's sample against the bound of the days before",
        "",
        f"{len(seq)} (run, edge) sample sets of `{db}`; bounds unclipped by the priors.",
        "",
        "| quantity | P_E | prefix | prefixes | next sample above b̂ |",
        "|---|---|---|---|---|",
    ]
    for key in sorted(k[:3] for k in tally if k[3] == "n"):
        n, over = tally[(*key, "n")], tally[(*key, "over")]
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {n} | {over} ({100 * over / n:.1f} %) |")
        print(key, n, over)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", help="a hierctl SQLite database with runs to read")
    args = ap.parse_args()
    md = [machine_line(), "", *monte_carlo()]
    if args.db:
        md += ["", *real_data(args.db)]
    write_section("pe_ties", "## Ties in eq. (pe) (bench/pe_ties.py)\n\n" + "\n".join(md))


if __name__ == "__main__":
    main()
