"""What Level 0's cheaper solver settings buy, and what they move (issue 19's rule 4).

Run: .venv/bin/python -m bench.bench_level0_options [DAYS] [ROUNDS] [--write]
(``--write``: section `level0-options` of docs/benchmarks.md)

Issue 19 asks for a 20-day paper run three times faster with every result of a fixed-seed run
unchanged. The solver calls alone are ~60 % of a run (section `speed`), so code that keeps
their inputs, and so their results, cannot be more than ~1.7x faster. This bench measures the
other side: the Level 0 settings that make the solvers cheaper, each run side by side with the
default on the same `paper` run (seed 0, no traces) at P_E 0.95 and 0.5, the settings
alternating in ROUNDS rounds (each keeps its lowest CPU time). Per setting: CPU time and its
ratio to the default's, customers served in all, the days whose served count differs from the
default run's, failed vehicle-days (out of charge, late or not back), LMPC fallbacks, and
whether the traversal digest (bench/profile_level0.py) is the default's.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from typing import Any

from bench._report import machine_line, write_section
from bench.profile_level0 import digest
from sim.engine import run
from sim.presets import preset

# name: (what the table says, the Level0Settings overrides)
OPTIONS: dict[str, tuple[str, dict[str, Any]]] = {
    "default": ("`batch_solver` ipopt, `batch_max_interval` 0.2 s, IPOPT `tol` 1e-6", {}),
    "fatrop": ('`batch_solver = "fatrop"` (same tolerance)', {"batch_solver": "fatrop"}),
    "batch intervals halved": (
        "`batch_max_interval = 0.4` (M halved on every edge)",
        {"batch_max_interval": 0.4},
    ),
    "IPOPT tol 1e-4": (
        "`ipopt_options.tol = 1e-4`",
        {"ipopt_options": {"print_level": 0, "tol": 1e-4, "max_iter": 200}},
    ),
}


@dataclass
class Outcome:
    cpu_s: float
    served: list[int]
    failures: int
    fallbacks: int
    digest: str


def one_run(pe: float, days: int, option: dict[str, Any]) -> Outcome:
    cfg = preset("paper").with_overrides(days=days, seed=0, p_e=pe, record_traces=False)
    if option:
        cfg = cfg.with_overrides(level0={**cfg.level0.model_dump(), **option})
    t0 = time.process_time()
    res = run(cfg)
    cpu = time.process_time() - t0
    vehicle_days = [v for d in res.days for v in d.vehicles]
    return Outcome(
        cpu_s=cpu,
        served=[sum(v.customers_served for v in d.vehicles) for d in res.days],
        failures=sum(v.stranded or v.late or not v.returned for v in vehicle_days),
        fallbacks=sum(t.fallbacks for v in vehicle_days for t in v.traversals),
        digest=digest(res),
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("days", nargs="?", type=int, default=20)
    ap.add_argument("rounds", nargs="?", type=int, default=2)
    ap.add_argument("--write", action="store_true", help="write section level0-options")
    args = ap.parse_args(argv)
    for _, option in OPTIONS.values():  # imports and each setting's solver builds, untimed
        one_run(0.95, 1, option)
    lines = [
        "## Level 0's cheaper solver settings: speed and what moves "
        "(bench/bench_level0_options.py)",
        "",
        machine_line(),
        "",
        f"`paper` preset, {args.days} days, seed 0, no traces; per P_E the settings alternate "
        f"in {args.rounds} rounds and each keeps its lowest CPU time (in one process, solvers "
        "built beforehand). *days differ*: days whose customers served differ from the default "
        "run's; *failed*: vehicle-days out of charge, late or not back.",
        "",
        "| P_E | setting | CPU [s] | / default | served | days differ | failed | fallbacks "
        "| same run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for pe in (0.95, 0.5):
        outs: dict[str, list[Outcome]] = {name: [] for name in OPTIONS}
        for r in range(args.rounds):
            for name, (_, option) in OPTIONS.items():
                o = one_run(pe, args.days, option)
                outs[name].append(o)
                print(f"P_E {pe} round {r + 1} {name:24s} CPU {o.cpu_s:6.2f} s  served "
                      f"{sum(o.served)}  failed {o.failures}  fallbacks {o.fallbacks}  "
                      f"digest {o.digest}", flush=True)  # fmt: skip
        base = outs["default"][0]
        base_cpu = min(o.cpu_s for o in outs["default"])
        for name, (label, _) in OPTIONS.items():
            o, cpu = outs[name][0], min(x.cpu_s for x in outs[name])
            differ = sum(a != b for a, b in zip(o.served, base.served, strict=True))
            same = "yes" if o.digest == base.digest else "no"
            lines.append(
                f"| {pe} | {label} | {cpu:.2f} | {cpu / base_cpu:.2f} | "
                f"{sum(o.served)} | {differ} | {o.failures} | {o.fallbacks} | {same} |"
            )
    lines += [
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_level0_options {args.days} {args.rounds} "
        "--write`.",
    ]
    print("\n".join(lines))
    if args.write:
        write_section("level0-options", "\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
