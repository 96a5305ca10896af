"""Where Level 0's time goes inside the engine: a few days of the ``paper`` preset.

Run: .venv/bin/python -m bench.profile_level0 [--days 5] [--seed 0] [--pe 0.95] [--profile]

Prints the timed run (no profiler: wall, Level 0 share, ms per control step, batch solves),
the engine's Level 0 checks of bench/bench_engine.py on it and a digest of every traversal
(executed time, arrival SOC, α̂, fallbacks; equal digests = the same run). With ``--profile``
a second, cProfile'd run splits Level 0 into its parts (cProfile inflates the Python parts).
To compare two versions of the code, run this script in each tree back to back (PYTHONPATH).
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import pstats
import time

import numpy as np

from bench.bench_engine import level0_checks
from sim.engine import run
from sim.presets import preset
from sim.results import RunResult

# (label, file suffix, function name, None = cumulative time | "self" = own time (C calls
# through ctypes, like the LMPC's buffer evaluation, count as own time) | "f@m" = cumulative
# time of the calls made from function f of controllers/m.py)
_PARTS: list[tuple[str, str, str, str | None]] = [
    ("DM0 step (all)", "controllers/dm0.py", "step", None),
    ("  LMPC solve (all)", "controllers/lmpc.py", "solve", None),
    ("    own time (incl. a buffer evaluation)", "controllers/lmpc.py", "solve", "self"),
    ("    CasADi Function call", "casadi/casadi.py", "__call__", "solve@lmpc"),
    ("    Function.stats", "casadi/casadi.py", "stats", "solve@lmpc"),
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
    for (file, _line, func), (_cc, _nc, tt, ct, callers) in stats.stats.items():  # type: ignore[attr-defined]
        if not (file.endswith(suffix) and func == name):
            continue
        if caller in (None, "self"):
            total += ct if caller is None else tt
            continue
        cname, cfile = caller.split("@")
        for (f2, _l2, fn2), (_c, _n, _t, ct2) in callers.items():
            if fn2 == cname and f2.endswith(f"controllers/{cfile}.py"):
                total += ct2
    return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pe", type=float, default=0.95)
    ap.add_argument("--profile", action="store_true", help="also a cProfile'd run, split")
    args = ap.parse_args()
    cfg = preset("paper").with_overrides(
        days=args.days, seed=args.seed, p_e=args.pe, record_traces=False
    )
    t0, c0 = time.perf_counter(), time.process_time()
    res = run(cfg)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    t = res.timing
    trs = [tr for d in res.days for v in d.vehicles for tr in v.traversals]
    print(
        f"paper preset, {args.days} days, seed {args.seed}, P_E {args.pe}: wall {wall:.2f} s "
        f"(CPU {cpu:.2f} s), "
        f"Level 0 {t.level0_s:.2f} s ({100 * t.level0_s / t.wall_s:.0f} %), "
        f"{t.control_steps} control steps, {len(trs)} traversals, "
        f"Level 0 per step {1e3 * t.level0_s / t.control_steps:.3f} ms"
    )
    pairs, rises, same, same_rises, checked, below = level0_checks(res, cfg)
    print(
        f"checks: repeated {pairs}, rose {rises}; same α̂/SOC_ref {same}, rose {same_rises}; "
        f"arrivals checked {checked}, below SOC_ref {below}; "
        f"fallbacks {sum(tr.fallbacks for tr in trs)}, restarts {sum(tr.restarts for tr in trs)}"
    )
    print(f"digest {digest(res)}")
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
