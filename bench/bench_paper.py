"""Paper reproduction targets (Sec. VI) on the default seed and on several seeds.

Per seed, three 20-day runs of the `paper` preset: P_E = 0.95 and 0.5 with `never`
re-planning (the paper's setting) and P_E = 0.5 with `on_divergence`; a fourth run, P_E 0.5
`never` with the other charging rule ('plan_time'), shows what that choice does. Checks:
d1, rise, safe, fast, fail, ondiv of :mod:`sim.findings` (the one home of the criteria).
Every run is one Dask task on an embedded cluster of ``jobs`` worker processes, the same path
as ``hierctl reproduce --seeds`` (:func:`app.batch.run_on_dask`).
Run: .venv/bin/python -m bench.bench_paper [n_seeds] [jobs]  (writes section `paper`)
"""

from __future__ import annotations

import sys

from app.batch import run_on_dask
from bench._report import machine_line, write_section
from sim.engine import run
from sim.findings import CHECKS, RunOutline, paper_findings
from sim.presets import preset


def _summary(pe: float, replan: str, seed: int, charging: str = "plan_soc") -> dict:
    cfg = preset("paper").with_overrides(
        p_e=pe, replan=replan, seed=seed, record_traces=False, world={"charging": charging}
    )
    r = run(cfg)
    return {
        "outline": RunOutline.of(r),
        "late": [sum(v.late for v in d.vehicles) for d in r.days],
        "wall": r.timing.wall_s,
    }


def evaluate(seed: int, a: dict, b: dict, c: dict) -> dict:
    """The checks of :mod:`sim.findings` for one seed, with the runs' summaries."""
    f = paper_findings(a["outline"], b["outline"], c["outline"])
    return {"seed": seed, **f.passed, "first_fail": b["outline"].first_strand,
            "a": a, "b": b, "c": c}  # fmt: skip


def main(n_seeds: int = 10, jobs: int = 2) -> None:
    runs = ((0.95, "never", "plan_soc"), (0.5, "never", "plan_soc"),
            (0.5, "on_divergence", "plan_soc"), (0.5, "never", "plan_time"))  # fmt: skip
    tasks = [(pe, rp, s, ch) for s in range(n_seeds) for pe, rp, ch in runs]
    done = dict(run_on_dask(_summary, tasks, None, jobs))
    outs = [done[i] for i in range(len(tasks))]
    rows = []
    for s in range(n_seeds):
        a, b, c, d = outs[4 * s : 4 * s + 4]
        rows.append(evaluate(s, a, b, c))
        e = rows[-1]
        e["d"] = d
        oa, ob, oc, od = (r["outline"] for r in (a, b, c, d))
        strands = sum(ob.strands), sum(oc.strands), sum(od.strands)
        print(s, {k: e[k] for k in CHECKS}, oa.planned, ob.planned, strands, flush=True)
    ok = lambda e: "✓" if e else "✗"  # noqa: E731
    lines = [
        "## Paper reproduction (Sec. VI)",
        "",
        machine_line(),
        "",
        "`paper` preset, 20 days, per seed three runs: P_E 0.95 and 0.5 planned once a day "
        "(`never`), P_E 0.5 with `on_divergence`. Checks: **d1** day-1 customers per vehicle "
        "within 6 ± 1.5; **rise** (0.95) mean planned customers of the last 5 days above day 1; "
        "**safe** (0.95) no vehicle out of charge in 20 days; **fast** (0.5) Σ planned over "
        "days 2–7 above 0.95's; **fail** (0.5) a vehicle out of charge within 14 days; "
        "**ondiv** (0.5) fewer failed vehicle-days (out of charge, late or not back) with "
        "on_divergence than never. "
        "Vehicles charge up to the plan's departure SOC (`charging = plan_soc`); the column "
        "*plan_time* is P_E 0.5 `never` with charging for the planned time instead.",
        "",
        "| seed | d1 (per vehicle) | planned/day P_E 0.95 | planned/day P_E 0.5 | first strand "
        "0.5 | strands (failed) 0.5 never / on_div / plan_time | d1 | rise | safe | fast | fail | "
        "ondiv |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in rows:
        a, b, c, d = (e[k]["outline"] for k in "abcd")
        lines.append(
            f"| {e['seed']} | {'/'.join(map(str, a.day1))} | {' '.join(map(str, a.planned))}"
            f" | {' '.join(map(str, b.planned))} | {e['first_fail'] or '-'} | "
            + " / ".join(f"{sum(o.strands)} ({sum(o.failures)})" for o in (b, c, d))
            + " | "
            + " | ".join(ok(e[k]) for k in CHECKS)
            + " |"
        )
    tot = {k: sum(bool(e[k]) for e in rows) for k in CHECKS}
    lines.append(
        "| **seeds passing** | | | | | | "
        + " | ".join(f"{tot[k]}/{n_seeds}" for k in CHECKS)
        + " |"
    )
    allp = sum(all(e[k] for k in CHECKS) for e in rows)
    strands = [sum(sum(e[r]["outline"].strands) for e in rows) for r in "bcd"]
    failed = [sum(sum(e[r]["outline"].failures) for e in rows) for r in "bc"]
    fail_time = sum(any(e["d"]["outline"].strands[:14]) for e in rows)
    lines += [
        "",
        f"All six checks on {allp}/{n_seeds} seeds; default seed 0: "
        + ", ".join(f"{k} {ok(rows[0][k])}" for k in CHECKS)
        + f". Out-of-charge vehicle-days at P_E 0.5 over all seeds: never {strands[0]}, "
        f"on_divergence {strands[1]}; failed vehicle-days never {failed[0]}, on_divergence "
        f"{failed[1]}; with plan_time charging {strands[2]} out of charge (a failure within 14 "
        f"days on {fail_time}/{n_seeds} seeds). Late vehicle-days at P_E 0.95: "
        f"{sum(sum(e['a']['late']) for e in rows)}.",
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_paper {n_seeds} {jobs}`.",
    ]
    write_section("paper", "\n".join(lines))


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    j = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    main(n, j)
