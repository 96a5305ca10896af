"""P_E as a learning rate (Sec. VI): speed of the rise against failures, over many worlds.

The paper compares two confidences, P_E = 0.95 and 0.5, and reads P_E as a learning rate:
lower learns faster but plans fail. This sweeps P_E on the `paper` preset's worlds with the
Level-1 surrogate of bench/calibrate_surrogate.py (DM1 + eq. (pe), no Level 0 solves; the
engine agrees with it within the noise of 30 seeds, docs/world.md) and reports, per P_E,
how fast the planned count rises and how often and how early a plan fails.

Run: .venv/bin/python -m bench.sweep_pe [SEEDS] [P_E,P_E,...]   (writes section `pe_sweep`
of docs/benchmarks.md; 50 seeds × 9 values take ~5 min on 2 cores)
"""

from __future__ import annotations

import statistics
import sys
from concurrent.futures import ProcessPoolExecutor

from bench._report import machine_line, write_section
from bench.calibrate_surrogate import _summary
from sim.findings import FAIL_BY, FAST_DAYS
from sim.presets import preset

DEFAULT_PE = (0.99, 0.95, 0.9, 0.8, 0.7, 0.5, 0.3, 0.2, 0.1)


def main(seeds: int = 50, values: tuple[float, ...] = DEFAULT_PE) -> None:
    world = preset("paper").world.model_dump()
    tasks = [(world, s, p) for p in values for s in range(seeds)]
    with ProcessPoolExecutor(2) as ex:
        outs = list(ex.map(_summary, tasks, chunksize=4))
    lo, hi = FAST_DAYS
    rows = []
    for i, p in enumerate(values):
        runs = outs[i * seeds : (i + 1) * seeds]
        firsts = [r.first_strand for r in runs if r.first_strand is not None]
        rows.append(
            (
                p,
                statistics.mean(sum(r.planned[lo - 1 : hi]) for r in runs),
                statistics.mean(r.planned[-1] for r in runs),
                sum(1 for f in firsts if f <= FAIL_BY),
                len(firsts),
                statistics.median(firsts) if firsts else None,
                statistics.mean(sum(r.strands) for r in runs),
            )
        )
        print(f"P_E {p}: {rows[-1][1:]}", flush=True)
    lines = [
        "## P_E as a learning rate (surrogate, bench/sweep_pe.py)",
        "",
        machine_line(),
        "",
        f"`paper` preset worlds, seeds 0–{seeds - 1}, 20 days, `never` re-planning, the "
        "Level-1 surrogate of `bench/calibrate_surrogate.py` (DM1 and eq. (pe) with "
        "modelled edge energy and time, no Level 0). Per P_E: customers planned (fleet) "
        f"summed over days {lo}–{hi} and on day 20 (means over worlds); worlds where a vehicle "
        f"runs out of charge within {FAIL_BY} days and within 20; the median first day of "
        "those; days with a strand per world.",
        "",
        f"| P_E | Σ planned days {lo}–{hi} | planned day 20 | fail ≤ day {FAIL_BY} | "
        "fail ≤ day 20 | median first fail | strand days / world |",
        "|---|---|---|---|---|---|---|",
    ]
    for p, fast, last, fail14, fail20, first, strands in rows:
        med = "–" if first is None else f"{first:g}"
        lines.append(
            f"| {p:g} | {fast:.1f} | {last:.1f} | {fail14}/{seeds} ({100 * fail14 / seeds:.0f} %)"
            f" | {fail20}/{seeds} | {med} | {strands:.2f} |"
        )
    pe_list = ",".join(f"{row[0]:g}" for row in rows)
    lines += ["", f"Reproduce: `.venv/bin/python -m bench.sweep_pe {seeds} {pe_list}`."]
    write_section("pe_sweep", "\n".join(lines))


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    pes = tuple(float(x) for x in sys.argv[2].split(",")) if len(sys.argv) > 2 else DEFAULT_PE
    main(n, pes)
