"""Where Level 0's time goes inside the engine: a few days of the ``paper`` preset.

Run: .venv/bin/python -m bench.profile_level0 [--days 5] [--seed 0] [--pe 0.95] [--profile]
     [--against FIELD=JSON ... [--rounds 2]]

Prints the timed run (no profiler: wall, Level 0 share, ms per control step, batch solves),
the engine's Level 0 checks of bench/bench_engine.py on it and a digest of every traversal
(executed time, arrival SOC, α̂, fallbacks; equal digests = the same run). With ``--profile``
a second, cProfile'd run splits Level 0 into its parts (cProfile inflates the Python parts).
``--against`` runs a second Level 0 configuration alternately with the default one and prints
the ratios of their Level 0 times (the machine is shared: compare within one invocation). To
compare two versions of the code, run the script in each tree back to back.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import json
import pstats
import time

import numpy as np

from bench.bench_engine import level0_checks
from sim.config import RunConfig
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult

# (label, file suffix, function name, None = cumulative time | "f@m" = cumulative time of the
# calls made from function f of controllers/m.py; f may list alternatives "f1|f2"). C calls
# through ctypes, like the LMPC's buffer evaluation, count as their caller's own time.
_LMPC_CALLERS = "solve|_rti_iteration@lmpc"  # the plain call: in solve before the buffer
_PARTS: list[tuple[str, str, str, str | None]] = [
    ("DM0 step (all)", "controllers/dm0.py", "step", None),
    ("  LMPC solve (all)", "controllers/lmpc.py", "solve", None),
    ("    SQP iterations (linearise + qpOASES)", "controllers/lmpc.py", "_rti_iteration", None),
    ("    CasADi Function call (plain)", "casadi/casadi.py", "__call__", _LMPC_CALLERS),
    ("    Function.stats", "casadi/casadi.py", "stats", _LMPC_CALLERS),
    ("  safe-set selection", "controllers/safe_set.py", "local", None),
    ("  accept + π0", "controllers/dm0.py", "_accept", None),
    ("  fallback", "controllers/dm0.py", "_fallback", None),
    ("begin_edge (all)", "controllers/dm0.py", "begin_edge", None),
    ("  batch OCP solve (all)", "controllers/batch.py", "solve", None),
    ("    IPOPT call", "casadi/casadi.py", "__call__", "solve@batch"),
    ("    resample + re-simulate", "controllers/batch.py", "resample", None),
    ("  safe-set prepare", "controllers/safe_set.py", "prepare", None),
    ("  QP Function rebuild (reset)", "controllers/lmpc.py", "_build_step", None),
    ("end_edge (all)", "controllers/agent.py", "end_edge", None),
]


def digest(res: RunResult) -> str:
    """A hash of every traversal's outcome: equal digests mean the same run."""
    fields = ("day", "vehicle", "from_node", "to_node", "executed_time", "executed_energy")
    fields += ("alpha_hat", "planned_time", "fallbacks", "restarts")
    rows = [
        [getattr(tr, f) for f in fields]
        for d in res.days
        for v in d.vehicles
        for tr in v.traversals
    ]
    return hashlib.sha256(np.array(rows, dtype=float).tobytes()).hexdigest()[:16]


def _cum(stats: pstats.Stats, suffix: str, name: str, caller: str | None) -> float:
    """Seconds in the function, as selected by ``caller`` (see ``_PARTS``)."""
    total = 0.0
    for (file, _line, func), (_cc, _nc, _tt, ct, callers) in stats.stats.items():  # type: ignore[attr-defined]
        if not (file.endswith(suffix) and func == name):
            continue
        if caller is None:
            total += ct
            continue
        cname, cfile = caller.split("@")
        for (f2, _l2, fn2), (_c, _n, _t, ct2) in callers.items():
            if fn2 in cname.split("|") and f2.endswith(f"controllers/{cfile}.py"):
                total += ct2
    return total


def _timed(cfg: RunConfig, label: str) -> float:
    """One run without profiler: prints its figures, checks and digest; returns Level 0 s."""
    t0, c0 = time.perf_counter(), time.process_time()
    res = run(cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = res.timing
    trs = [tr for d in res.days for v in d.vehicles for tr in v.traversals]
    pairs, rises, same, same_rises, checked, below, *_ = level0_checks(res, cfg)
    print(
        f"{label}wall {wall:.2f} s (CPU {cpu:.2f} s), Level 0 {t.level0_s:.2f} s "
        f"({100 * t.level0_s / t.wall_s:.0f} %), {t.control_steps} control steps, "
        f"{len(trs)} traversals, Level 0 per step {1e3 * t.level0_s / t.control_steps:.3f} ms\n"
        f"{label}checks: repeated {pairs}, rose {rises}; same α̂/SOC_ref {same}, rose "
        f"{same_rises}; arrivals checked {checked}, below SOC_ref {below}; fallbacks "
        f"{sum(tr.fallbacks for tr in trs)}, restarts {sum(tr.restarts for tr in trs)}; "
        f"digest {digest(res)}",
        flush=True,
    )
    return t.level0_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pe", type=float, default=0.95)
    ap.add_argument("--profile", action="store_true", help="also a cProfile'd run, split")
    ap.add_argument(
        "--against",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="Level0Settings override of a second configuration, run alternately with the "
        "default one (--rounds times each; ratios printed), e.g. batch_warm_start=false",
    )
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    cfg = preset("paper").with_overrides(
        days=args.days, seed=args.seed, p_e=args.pe, record_traces=False
    )
    print(f"paper preset, {args.days} days, seed {args.seed}, P_E {args.pe}")
    if args.against:
        other = {k: json.loads(v) for k, v in (a.split("=", 1) for a in args.against)}
        cfg_b = cfg.with_overrides(level0={**cfg.level0.model_dump(), **other})
        l0 = {"default": [], "against": []}
        for _ in range(args.rounds):
            for name, c in (("against", cfg_b), ("default", cfg)):
                l0[name].append(_timed(c, f"{name:8s}"))
        ratios = [d / b for d, b in zip(l0["default"], l0["against"], strict=True)]
        print(f"Level 0 time default / against {other}: " + ", ".join(f"{r:.2f}" for r in ratios))
    else:
        _timed(cfg, "")
    if not args.profile:
        return
    prof = cProfile.Profile()
    prof.enable()
    res2 = run(cfg)
    prof.disable()
    stats = pstats.Stats(prof)
    l0 = res2.timing.level0_s
    print(f"\ncProfile'd run: Level 0 {l0:.2f} s (wall {res2.timing.wall_s:.2f} s)")
    print(f"{'part':44s} {'s':>7s} {'% of L0':>8s}")
    for label, suffix, name, caller in _PARTS:
        sec = _cum(stats, suffix, name, caller)
        print(f"{label:44s} {sec:7.2f} {100 * sec / l0:7.1f} %")


if __name__ == "__main__":
    main()
