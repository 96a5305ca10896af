"""The batch OCP on IPOPT and on fatrop, run for run over several seeds (issue 19).

Run: .venv/bin/python -m bench.compare_batch_solvers PRESET DAYS SEEDS [P_E]
     e.g. `paper 20 0-3 0.95`, `small 10 0-7`   (writes section
     `batch_solvers_<preset>[_pe<P_E>]` of docs/benchmarks.md)

For each seed, the same run with `level0.batch_solver` = "ipopt" (the default) and "fatrop",
one after the other in this process: the CPU time of each, the LMPC fallbacks, customers
served, failed vehicle-days, the engine's Level 0 checks (bench/bench_engine.py: repeated
traversals whose time rose by more than a step, arrivals below SOC_ref) and whether the two
runs agree: served per vehicle and day, executed times, the largest visit-SOC difference.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from bench._report import machine_line, write_section
from bench.bench_engine import level0_checks
from sim.config import RunConfig
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult


def one(cfg: RunConfig, solver: str) -> tuple[float, RunResult]:
    cfg = cfg.model_copy(update={"level0": cfg.level0.model_copy(update={"batch_solver": solver})})
    t0 = time.process_time()
    res = run(cfg)
    return time.process_time() - t0, res


def agreement(a: RunResult, b: RunResult) -> str:
    """Whether the two runs agree: served per vehicle and day, executed times, and the visit
    SOCs of the vehicle-days that visit the same nodes in the same order (on another route a
    SOC difference says nothing)."""
    served = [[v.customers_served for v in d.vehicles] for d in a.days] == [
        [v.customers_served for v in d.vehicles] for d in b.days
    ]
    ta = [t.executed_time for d in a.days for v in d.vehicles for t in v.traversals]
    tb = [t.executed_time for d in b.days for v in d.vehicles for t in v.traversals]
    if len(ta) != len(tb):
        return f"served per day {'equal' if served else 'differ'}; other traversals"
    times = int(np.sum(np.abs(np.array(ta) - np.array(tb)) > 1e-9))
    soc, rerouted = 0.0, 0
    for da, db in zip(a.days, b.days, strict=True):
        for va, vb in zip(da.vehicles, db.vehicles, strict=True):
            if [x.node for x in va.visits] != [y.node for y in vb.visits]:
                rerouted += 1
                continue
            for x, y in zip(va.visits, vb.visits, strict=True):
                soc = max(soc, abs(x.soc - y.soc))
    return (
        f"served per day {'equal' if served else 'differ'}; {times} executed times differ; "
        f"{rerouted} vehicle-days on other routes; on the same routes visit SOC within "
        f"{soc:.4f}"
    )


def summary(res: RunResult, cfg: RunConfig) -> tuple[int, int, int, str]:
    trs = [t for d in res.days for v in d.vehicles for t in v.traversals]
    pairs, rises, *_, checked, below, _, _, _ = level0_checks(res, cfg)
    return (
        sum(t.fallbacks for t in trs),
        sum(v.customers_served for d in res.days for v in d.vehicles),
        sum(bool(v.failed) for d in res.days for v in d.vehicles),
        f"{rises}/{pairs} rose, {below}/{checked} below",
    )


def seeds_of(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def main(name: str, days: int, seeds: list[int], p_e: float | None) -> None:
    rows = []
    cpu_total = {"ipopt": 0.0, "fatrop": 0.0}
    for seed in seeds:
        cfg = preset(name).with_overrides(days=days, seed=seed)
        if p_e is not None:
            cfg = cfg.with_overrides(p_e=p_e)
        runs = {s: one(cfg, s) for s in ("ipopt", "fatrop")}
        (ci, ri), (cf, rf) = runs["ipopt"], runs["fatrop"]
        cpu_total["ipopt"] += ci
        cpu_total["fatrop"] += cf
        si, sf = summary(ri, cfg), summary(rf, cfg)
        row = (
            f"| {seed} | {ci:.1f} → {cf:.1f} ({ci / cf:.2f}×) | {si[0]} / {sf[0]} | "
            f"{si[1]} / {sf[1]} | {si[2]} / {sf[2]} | {si[3]} / {sf[3]} | {agreement(ri, rf)} |"
        )
        rows.append(row)
        print(row, flush=True)
    ratio = cpu_total["ipopt"] / cpu_total["fatrop"]
    pe_text = f"P_E {p_e}" if p_e is not None else "the preset's P_E"
    lines = [
        f"## Batch OCP on IPOPT and on fatrop, `{name}` (bench/compare_batch_solvers.py)",
        "",
        machine_line(),
        "",
        f"`{name}` preset, {days} days, {pe_text}, seeds {seeds[0]}–{seeds[-1]}; each seed run "
        "with the batch on IPOPT (the default) and on fatrop, one after the other (CPU time). "
        "Pairs are IPOPT / fatrop. Level 0 checks as in section *Engine*: repeated traversals "
        "whose time rose by more than a step, arrivals (plan held) below SOC_ref. 1-minute "
        f"load average {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} cores.",
        "",
        "| seed | CPU [s] | LMPC fallbacks | served | failed vehicle-days | Level 0 checks "
        "| the two runs |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
        f"All seeds: {cpu_total['ipopt']:.1f} s → {cpu_total['fatrop']:.1f} s of CPU "
        f"({ratio:.2f}× less on fatrop).",
        "",
        f"Reproduce: `.venv/bin/python -m bench.compare_batch_solvers {name} {days} "
        f"{seeds[0]}-{seeds[-1]}{'' if p_e is None else f' {p_e}'}`.",
    ]
    section = f"batch_solvers_{name}" + ("" if p_e is None else f"_pe{p_e}")
    write_section(section, "\n".join(lines))
    print("\n".join(lines[-3:]))


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit("usage: python -m bench.compare_batch_solvers PRESET DAYS SEEDS [P_E]")
    main(
        sys.argv[1],
        int(sys.argv[2]),
        seeds_of(sys.argv[3]),
        float(sys.argv[4]) if len(sys.argv) > 4 else None,
    )
