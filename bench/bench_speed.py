"""Where the time of a 20-day paper run goes, and the batch back ends side by side (issue 19).

Run: .venv/bin/python -m bench.bench_speed [DAYS] [ROUNDS]   (writes section `speed` of
docs/benchmarks.md)

Runs the `paper` preset (P_E 0.95) in five configurations, alternately in one process, ROUNDS
times each: the default (batch OCP on fatrop with DM0's plan cache, the LMPC's QP on DAQP,
the router's label loops compiled), IPOPT without the cache on qpOASES (the default before
issue 32), fatrop without the cache, the default with the LMPC's QP on qpOASES alone, and the
default with the label loops interpreted
(planners/native.py's reference path). Prints and
records the CPU time of each run (robust to other jobs on a shared machine), the ratios, and
the split of the time between the solvers (IPOPT or fatrop inside the batch solve, one SQP
iteration of the LMPC: its linearisation and QP, on qpOASES's fused call or on DAQP, measured
around those calls), Level 1 and the Python around them. The runs' results are compared with the
default's: served customers per day, failures, executed times, visit SOCs. Also the first
use's compile time of the label loops (into an empty cache, in a process of its own) and
where the cache lives.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

import planners.routing as routing
from bench._report import machine_line, write_section
from controllers.batch import BatchOCP
from controllers.lmpc import LMPC
from planners import native
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult, to_dict

TARGET_S = 12.0
# name: (Level 0 overrides of the default, router's label loops compiled)
DEFAULT = "default (fatrop + plan cache + DAQP)"
BEFORE = {"batch_solver": "ipopt", "batch_cache": False, "qp_solver": "qpoases"}
CONFIGS: dict[str, tuple[dict[str, object], bool]] = {
    DEFAULT: ({}, True),
    "IPOPT, no cache, qpOASES (before issue 32)": (BEFORE, True),
    "fatrop, no cache": ({"batch_cache": False}, True),
    "default on qpOASES (before DAQP)": ({"qp_solver": "qpoases"}, True),
    "label loops interpreted": ({}, False),
}
QP = "LMPC SQP iteration"


@contextmanager
def timed_calls(spent: dict[str, float]) -> Iterator[None]:
    """Add the seconds spent in the batch solve's NLP call and in the LMPC's QP call."""
    orig_solver, orig_iterate = BatchOCP._solver, LMPC._iterate

    def solver(self: BatchOCP, m: int, kind: str = "ipopt") -> Callable:
        inner = orig_solver(self, m, kind)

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

    def iterate(self: LMPC) -> str | None:
        t0 = time.process_time()
        try:
            return orig_iterate(self)
        finally:
            spent[QP] += time.process_time() - t0

    BatchOCP._solver, LMPC._iterate = solver, iterate  # type: ignore[method-assign]
    try:
        yield
    finally:
        BatchOCP._solver, LMPC._iterate = orig_solver, orig_iterate  # type: ignore[method-assign]


def one_run(
    days: int, level0: dict[str, object], compiled: bool
) -> tuple[float, dict[str, float], RunResult]:
    cfg = preset("paper").with_overrides(days=days)
    cfg = cfg.model_copy(
        update={"level0": cfg.level0.model_validate({**cfg.level0.model_dump(), **level0})}
    )
    spent: dict[str, float] = defaultdict(float)
    saved = routing._ops
    if not compiled:
        routing._ops = importlib.import_module("planners.labels")
    try:
        with timed_calls(spent):
            cpu0 = time.process_time()
            res = run(cfg)
            cpu = time.process_time() - cpu0
    finally:
        routing._ops = saved
    return cpu, dict(spent), res


def first_use() -> tuple[float, float]:
    """Wall seconds of a process that imports the router into an empty cache (it compiles
    the label loops) and of one that finds them there."""
    code = "import planners.routing as r, sys; sys.exit(not r._ops.__file__.endswith('.so'))"
    times = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "HIERCTL_CACHE_DIR": cache}
        for _ in range(2):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=600)
            times.append(time.perf_counter() - t0)
    return times[0], times[1]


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


def _summary(res: RunResult, key: str) -> object:
    return to_dict(res)["summary"][key]


def main(days: int = 20, rounds: int = 1) -> None:
    load = os.getloadavg()[0]
    print(f"label loops: {routing._ops.__file__}", flush=True)
    runs: dict[str, list[tuple[float, dict[str, float], RunResult]]] = {k: [] for k in CONFIGS}
    for _ in range(rounds):
        for name, (level0, compiled) in CONFIGS.items():
            cpu, spent, res = one_run(days, level0, compiled)
            runs[name].append((cpu, spent, res))
            print(f"{name}: CPU {cpu:.1f} s, wall {res.timing.wall_s:.1f} s", flush=True)
    compile_s, cached_s = first_use()
    best = {k: min(v, key=lambda r: r[0]) for k, v in runs.items()}
    lines = [
        "## Speed: where a paper run's time goes (bench/bench_speed.py)",
        "",
        machine_line(),
        "",
        f"The `paper` preset, {days} days, P_E 0.95, traces recorded; the default (batch OCP "
        "on fatrop with DM0's plan cache, the LMPC's QP on DAQP, the router's label loops "
        "compiled), IPOPT without the cache on qpOASES (the default before issue 32), fatrop "
        "without the cache, the default with the LMPC's QP on qpOASES (`qp_solver = "
        '"qpoases"`) and with the label loops '
        f"interpreted, alternately in one process, {rounds} round(s) each; the table shows "
        "each one's lowest CPU time. *Batch NLP solver* = CPU inside the IPOPT or fatrop "
        "call; *LMPC QP* = CPU inside the LMPC's SQP iterations (linearisation and QP: "
        "qpOASES's fused call, or DAQP with its glue); Level 1 = SA1/DM1 (mostly the exact "
        "router); *rest* = everything else (the Python of the Level 0 step, the plant, SimPy, "
        f"recording). Target of issue 19: ≤ {TARGET_S:g} s per run. 1-minute load average "
        f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end, on {os.cpu_count()} "
        "cores.",
        "",
        "| configuration | CPU [s] | wall [s] | target | batch NLP solver | LMPC QP | Level 1 "
        "| rest |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, (cpu, spent, res) in best.items():
        nlp, qp = spent.get("batch NLP solver", 0.0), spent.get(QP, 0.0)
        l1 = res.timing.level1_s * cpu / res.timing.wall_s  # wall share → CPU seconds
        rest = cpu - nlp - qp - l1
        lines.append(
            f"| {name} | {cpu:.1f} | {res.timing.wall_s:.1f} | "
            f"{'met' if cpu <= TARGET_S else 'MISSED'} | {nlp:.1f} s ({100 * nlp / cpu:.0f} %) | "
            f"{qp:.1f} s ({100 * qp / cpu:.0f} %) | {l1:.1f} s ({100 * l1 / cpu:.0f} %) | "
            f"{rest:.1f} s ({100 * rest / cpu:.0f} %) |"
        )
    base = best[DEFAULT]
    lines.append("")
    for name in [n for n in CONFIGS if n != DEFAULT]:
        other = best[name]
        lines.append(
            f"- CPU ratio {name} / default: {other[0] / base[0]:.2f}; its results against the "
            "default's: "
            + "; ".join(f"{k}: {v}" for k, v in compare(base[2], other[2]).items())
            + f"; batch plans from the cache: {_summary(other[2], 'batch_cached_traversals')}"
            + f"; QPs on qpOASES after DAQP failed: {_summary(other[2], 'qp_fallbacks')}"
        )
    lines += [
        f"- Label loops' first use (planners/native.py): a process importing the router into "
        f"an empty cache took {compile_s:.1f} s (Cython and the C compiler), the next one "
        f"{cached_s:.1f} s; the cache is `{native.cache_dir()}` here "
        "(`HIERCTL_CACHE_DIR`, else `$XDG_CACHE_HOME/hierctl`, else `~/.cache/hierctl`).",
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_speed {days} {rounds}`.",
    ]
    write_section("speed", "\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main(
        int(sys.argv[1]) if len(sys.argv) > 1 else 20, int(sys.argv[2]) if len(sys.argv) > 2 else 1
    )
