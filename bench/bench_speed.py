"""Where the time of a 20-day paper run goes, and the batch back ends side by side (issue 19).

Run: .venv/bin/python -m bench.bench_speed [DAYS] [ROUNDS]   (writes section `speed` of
docs/benchmarks.md)

Runs the `paper` preset (P_E 0.95) with the default Level 0 (batch OCP on IPOPT) and with the
batch OCP on fatrop, alternately in one process, ROUNDS times each; prints and records the CPU
time of each run (robust to other jobs on a shared machine), the ratio, and the split of the
time between the solvers (IPOPT or fatrop inside the batch solve, qpOASES + the linearisation
inside the LMPC's buffer call, measured around those calls) and the Python around them. The
two runs' results are compared: served customers per day, failures, executed times, visit SOCs.
"""

from __future__ import annotations

import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from bench._report import machine_line, write_section
from controllers.batch import BatchOCP
from controllers.lmpc import LMPC
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult

TARGET_S = 12.0


@contextmanager
def timed_calls(spent: dict[str, float]) -> Iterator[None]:
    """Add the seconds spent in the batch solve's NLP call and in the LMPC's QP call."""
    orig_solver, orig_rti = BatchOCP._solver, LMPC._rti_iteration

    def solver(self: BatchOCP, m: int) -> Callable:
        inner = orig_solver(self, m)

        class Timed:
            def __call__(self, **kw: object) -> object:
                t0 = time.process_time()
                try:
                    return inner(**kw)
                finally:
                    spent["batch NLP solver"] += time.process_time() - t0

            def stats(self) -> dict:
                return inner.stats()

        return Timed()

    def rti(self: LMPC) -> str | None:
        t0 = time.process_time()
        try:
            return orig_rti(self)
        finally:
            spent["LMPC QP (lin + qpOASES)"] += time.process_time() - t0

    BatchOCP._solver, LMPC._rti_iteration = solver, rti  # type: ignore[method-assign]
    try:
        yield
    finally:
        BatchOCP._solver, LMPC._rti_iteration = orig_solver, orig_rti  # type: ignore[method-assign]


def one_run(days: int, batch_solver: str) -> tuple[float, dict[str, float], RunResult]:
    cfg = preset("paper").with_overrides(days=days)
    cfg = cfg.model_copy(
        update={"level0": cfg.level0.model_copy(update={"batch_solver": batch_solver})}
    )
    spent: dict[str, float] = defaultdict(float)
    with timed_calls(spent):
        cpu0 = time.process_time()
        res = run(cfg)
        cpu = time.process_time() - cpu0
    return cpu, dict(spent), res


def compare(a: RunResult, b: RunResult) -> dict[str, object]:
    served = [[v.customers_served for v in d.vehicles] for d in a.days] == [
        [v.customers_served for v in d.vehicles] for d in b.days
    ]
    fails_a = [(d.day, v.vehicle) for d in a.days for v in d.vehicles if v.failed]
    fails_b = [(d.day, v.vehicle) for d in b.days for v in d.vehicles if v.failed]
    ta = np.array([t.executed_time for d in a.days for v in d.vehicles for t in v.traversals])
    tb = np.array([t.executed_time for d in b.days for v in d.vehicles for t in v.traversals])
    soc = 0.0
    for da, db in zip(a.days, b.days, strict=True):
        for va, vb in zip(da.vehicles, db.vehicles, strict=True):
            if len(va.visits) == len(vb.visits):
                for x, y in zip(va.visits, vb.visits, strict=True):
                    soc = max(soc, abs(x.soc - y.soc))
            else:
                soc = float("inf")
    return {
        "served per day equal": served,
        "failures": (len(fails_a), len(fails_b)),
        "traversals": (ta.size, tb.size),
        "executed times differing": int(np.sum(np.abs(ta - tb) > 1e-9))
        if ta.size == tb.size
        else "counts differ",
        "largest visit SOC difference": f"{soc:.4f}",
    }


def main(days: int = 20, rounds: int = 1) -> None:
    load = os.getloadavg()[0]
    runs: dict[str, list[tuple[float, dict[str, float], RunResult]]] = {"ipopt": [], "fatrop": []}
    for _ in range(rounds):
        for solver in ("ipopt", "fatrop"):
            cpu, spent, res = one_run(days, solver)
            runs[solver].append((cpu, spent, res))
            print(f"batch on {solver}: CPU {cpu:.1f} s, wall {res.timing.wall_s:.1f} s", flush=True)
    best = {k: min(v, key=lambda r: r[0]) for k, v in runs.items()}
    lines = [
        "## Speed: where a paper run's time goes (bench/bench_speed.py)",
        "",
        machine_line(),
        "",
        f"The `paper` preset, {days} days, P_E 0.95, traces recorded; the default Level 0 "
        "(batch OCP on IPOPT) and the batch OCP on fatrop, alternately in one process, "
        f"{rounds} round(s) each; the table shows each one's lowest CPU time. *Batch NLP "
        "solver* = CPU inside the IPOPT or fatrop call; *LMPC QP* = CPU inside the LMPC's "
        "fused linearisation + qpOASES call; Level 1 = SA1/DM1 (mostly the exact router); "
        "*rest* = everything else (the Python of the Level 0 step, the plant, SimPy, "
        f"recording). Target of issue 19: ≤ {TARGET_S:g} s per run. 1-minute load average "
        f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} "
        "cores.",
        "",
        "| batch solver | CPU [s] | wall [s] | target | batch NLP solver | LMPC QP | Level 1 "
        "| rest |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (cpu, spent, res) in best.items():
        nlp, qp = spent.get("batch NLP solver", 0.0), spent.get("LMPC QP (lin + qpOASES)", 0.0)
        l1 = res.timing.level1_s * cpu / res.timing.wall_s  # wall share → CPU seconds
        rest = cpu - nlp - qp - l1
        lines.append(
            f"| {name} | {cpu:.1f} | {res.timing.wall_s:.1f} | "
            f"{'met' if cpu <= TARGET_S else 'MISSED'} | {nlp:.1f} s ({100 * nlp / cpu:.0f} %) | "
            f"{qp:.1f} s ({100 * qp / cpu:.0f} %) | {l1:.1f} s ({100 * l1 / cpu:.0f} %) | "
            f"{rest:.1f} s ({100 * rest / cpu:.0f} %) |"
        )
    ratio = best["ipopt"][0] / best["fatrop"][0]
    same = compare(best["ipopt"][2], best["fatrop"][2])
    lines += [
        "",
        f"CPU ratio IPOPT / fatrop: {ratio:.2f}. Results of the two runs: "
        + "; ".join(f"{k}: {v}" for k, v in same.items())
        + ".",
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_speed {days} {rounds}`.",
    ]
    write_section("speed", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 20, int(sys.argv[2]) if len(sys.argv) > 2 else 1
    )
