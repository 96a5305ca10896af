"""Speed of the exact per-group router (``planners.routing.route_group``) on real DM1 calls.

Run: .venv/bin/python -m bench.profile_routing [--against REV ...] [--rounds 3] [--calls PATH]
     [--cold] [--profile] [--write]

1. Records the ``route_group`` calls DM1 makes in the Level-1-only surrogate of the paper
   run (bench/calibrate_surrogate.py, ``paper`` preset, 20 days) for (seed, p_e) = (0, 0.95),
   (0, 0.5) and (1, 0.95), answered by the reference. With ``--calls PATH`` they are loaded
   from PATH if it exists, else recorded and pickled there (re-runs skip the recording).
2. Replays every call, in DM1's order, through the reference (``planners/routing.py`` at git
   revision REV, loaded from ``git show REV:planners/routing.py`` into a module of its own)
   and through the working tree's, alternately call by call in one process (the machine is
   shared: only the ratio within one run is meaningful), asserting identical routes (nodes,
   charge times, served, tour time bit for bit, feasibility) and comparing ``work``.

The working tree's router shares the labels of common served sets between the calls of one
plan (module doc of planners/routing.py); each round starts it afresh, so a round costs what
DM1's sequence of calls costs. ``--cold`` starts it afresh before every call instead (no
sharing: the speed of a lone call). Prints each side's total (per call, the best of the
rounds), their ratio and whether the ``work`` counts agree. ``--against`` names a
reference: by default f6eab20, the revision before the router was optimised; e.g.
``--against HEAD`` compares with the last commit, ``--against HEAD~3`` with an older one, and
``--against interpreted`` with the working tree's router running its label loops
(planners/labels.py) interpreted instead of compiled; repeated, one comparison each.
``--profile`` adds a cProfile of the working tree's router over the calls, in order.
"""

from __future__ import annotations

import argparse
import cProfile
import gc
import importlib
import pickle
import pstats
import subprocess
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import planners.dm1 as dm1
import planners.routing as routing
from bench._report import machine_line, write_section
from planners.routing import Route

DEFAULT_REV = "f6eab20"
INTERPRETED = "interpreted"  # --against: the working tree's router, label loops interpreted
RUNS = ((0, 0.95), (0, 0.5), (1, 0.95))

Call = tuple[tuple[Any, ...], dict[str, Any]]


def reference_module(rev: str) -> types.ModuleType:
    """``planners/routing.py`` at git revision ``rev`` as a separate module; ``interpreted``:
    the working tree's, with its label loops interpreted (planners/native.py)."""
    root = Path(__file__).resolve().parent.parent
    if rev == INTERPRETED:
        src = (root / "planners" / "routing.py").read_text()
    else:
        src = subprocess.run(
            ["git", "show", f"{rev}:planners/routing.py"],
            cwd=root,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    mod = types.ModuleType(f"routing_at_{rev}")
    mod.__file__ = f"{rev}:planners/routing.py"
    sys.modules[mod.__name__] = mod  # dataclasses look their module up
    exec(compile(src, mod.__file__, "exec"), mod.__dict__)
    if rev == INTERPRETED:
        mod._ops = importlib.import_module("planners.labels")  # type: ignore[attr-defined]
    return mod


def record(route_group: Callable[..., Route]) -> list[Call]:
    """The calls DM1 makes to the router in the surrogate runs of ``RUNS``."""
    from bench.calibrate_surrogate import simulate
    from sim.presets import preset

    calls: list[Call] = []

    def recorder(*args: Any, **kwargs: Any) -> Route:
        calls.append((args, kwargs))
        return route_group(*args, **kwargs)

    saved = dm1.route_group
    dm1.route_group = recorder
    try:
        for seed, p_e in RUNS:
            simulate(preset("paper").world, seed, p_e, days=20)
    finally:
        dm1.route_group = saved
    return calls


def same(a: Route, b: Route) -> bool:
    """Identical routes, floats bit for bit (``Route.__eq__`` would also accept 0.0 == -0.0)."""
    return (
        a.nodes == b.nodes
        and [x.hex() for x in a.charge_times] == [x.hex() for x in b.charge_times]
        and a.served == b.served
        and float(a.tour_time).hex() == float(b.tour_time).hex()
        and a.feasible == b.feasible
    )


def fresh(*modules: types.ModuleType) -> None:
    """Forget the labels the routers share between calls (those that do)."""
    for mod in (routing, *modules):
        shared = getattr(mod, "_LATTICES", None)
        if shared is not None:
            shared.clear()


def compare(
    calls: list[Call],
    old: Callable[..., Route],
    new: Callable[..., Route],
    rounds: int,
    cold: bool = False,
    ref: types.ModuleType | None = None,
) -> tuple[float, float, bool]:
    """Total seconds of ``old`` and ``new`` over ``calls`` (per call the best of ``rounds``,
    interleaved call by call); raises on any differing route. Also whether every ``work``
    agrees. ``cold``: ``new`` shares nothing between calls."""
    for args, kwargs in calls:  # build both modules' lookup tables outside the timing
        old(*args, **kwargs)
        new(*args, **kwargs)
    t_old = [0.0] * len(calls)
    t_new = [0.0] * len(calls)
    work_same = True
    clock = time.perf_counter
    refs = () if ref is None else (ref,)
    for r in range(rounds):
        fresh(*refs)
        gc.collect()
        for k, (args, kwargs) in enumerate(calls):
            if cold:
                fresh(*refs)
            # alternate which goes first so neither always meets a warm cache
            first, second = (old, new) if (k + r) % 2 == 0 else (new, old)
            t0 = clock()
            a = first(*args, **kwargs)
            t1 = clock()
            b = second(*args, **kwargs)
            t2 = clock()
            if first is old:
                ro, rn, dto, dtn = a, b, t1 - t0, t2 - t1
            else:
                ro, rn, dto, dtn = b, a, t2 - t1, t1 - t0
            if not same(ro, rn):
                raise AssertionError(f"call {k}: routes differ\n  old {ro}\n  new {rn}")
            work_same &= ro.work == rn.work
            t_old[k] = dto if r == 0 else min(t_old[k], dto)
            t_new[k] = dtn if r == 0 else min(t_new[k], dtn)
    return sum(t_old), sum(t_new), work_same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--against",
        action="append",
        help=f"git revision of a reference, or '{INTERPRETED}' (the working tree's router with "
        f"its label loops interpreted); repeatable, one comparison each (default {DEFAULT_REV})",
    )
    ap.add_argument("--rounds", type=int, default=3, help="replays (per-call best is kept)")
    ap.add_argument("--calls", type=Path, help="pickle of recorded calls (made if missing)")
    ap.add_argument("--cold", action="store_true", help="no sharing between calls")
    ap.add_argument("--profile", action="store_true", help="cProfile the new router too")
    ap.add_argument(
        "--write", action="store_true", help="write the figures to docs/benchmarks.md (routing)"
    )
    args = ap.parse_args()
    against = args.against or [DEFAULT_REV]

    refs = [reference_module(rev) for rev in against]
    if args.calls is not None and args.calls.exists():
        calls = pickle.loads(args.calls.read_bytes())
    else:
        t0 = time.perf_counter()
        calls = record(refs[0].route_group)
        print(f"recorded {len(calls)} calls in {time.perf_counter() - t0:.1f} s")
        if args.calls is not None:
            args.calls.write_bytes(pickle.dumps(calls))
    sizes = sorted({len(a[1]) for a, _ in calls})
    print(f"{len(calls)} calls, group sizes {sizes[0]}..{sizes[-1]}")
    print(f"working tree's label loops: {routing._ops.__file__}")

    mode = "cold: nothing shared between calls" if args.cold else "calls in DM1's order"
    rows, all_same = [], True
    for rev, ref in zip(against, refs, strict=True):
        t_old, t_new, work_same = compare(
            calls, ref.route_group, routing.route_group, args.rounds, args.cold, ref
        )
        all_same &= work_same
        print(f"identical routes on all {len(calls)} calls; work identical: {work_same}")
        print(f"reference ({rev}): {t_old:.3f} s   {1e3 * t_old / len(calls):.2f} ms/call")
        print(f"working tree:       {t_new:.3f} s   {1e3 * t_new / len(calls):.2f} ms/call")
        print(f"ratio old/new: {t_old / t_new:.2f}x  ({mode}; per call the best of {args.rounds})")
        name = "the working tree, label loops interpreted" if rev == INTERPRETED else f"`{rev}`"
        rows.append(f"| {name} | {mode} | {t_old:.2f} | {t_new:.2f} | {t_old / t_new:.2f}× |")
    work = sum(routing.route_group(*a, **k).work for a, k in calls)
    print(f"labels expanded (work) in total: {work}")
    if args.write:
        desc = (
            f"{len(calls)} `route_group` calls recorded from DM1 in the Level-1 surrogate of the "
            f"paper run (groups of {sizes[0]}–{sizes[-1]} customers), replayed in DM1's order "
            f"through each reference and the working tree (label loops compiled, "
            f"planners/native.py), alternately call by call in one process; per call the best "
            f"of {args.rounds} rounds. Routes identical on every call, floats bit for bit; "
            f"`work` (labels expanded) identical: {all_same}."
        )
        refs_flags = " ".join(f"--against {rev}" for rev in against)
        write_section("routing", "\n".join([
            "## Exact router (planners/routing.py)", "", machine_line(), "", desc, "",
            "| reference | mode | reference [s] | working tree [s] | ratio |",
            "|---|---|---|---|---|", *rows,
            "", f"Reproduce: `.venv/bin/python -m bench.profile_routing {refs_flags} --write` "
            "(`--cold`: lone calls, nothing shared).",
        ]))  # fmt: skip

    if args.profile:
        fresh()
        prof = cProfile.Profile()
        prof.enable()
        for a, k in calls:
            routing.route_group(*a, **k)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(10)


if __name__ == "__main__":
    main()
