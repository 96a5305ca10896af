"""Two versions of the code on the same 20-day paper run, side by side: the speed-up as a ratio.

Run: .venv/bin/python -m bench.bench_versions REV [DAYS] [ROUNDS] [--pe 0.95] [--write]

Checks revision REV out into a temporary git worktree and runs ``bench/profile_level0.py``
(the ``paper`` preset, seed 0, traces off) in that tree and in this one, alternately, each in
a process of its own with this virtual environment (compiled label loops come from the shared
cache, keyed by their source). Prints each run's CPU and wall time and the traversal digest
(equal digests = the same run), and the ratio REV / this tree of the lowest CPU times: the
machine is shared and its speed drifts by tens of percent over minutes, so only a ratio taken
in one invocation compares two versions. ``--write`` writes section ``versions`` of
docs/benchmarks.md. REV must have ``bench/profile_level0.py`` (since 2026-12-12).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from bench._report import machine_line, write_section

ROOT = Path(__file__).resolve().parent.parent
_LINE = re.compile(r"wall ([\d.]+) s \(CPU ([\d.]+) s\)")
_DIGEST = re.compile(r"digest ([0-9a-f]{16})")


def timed_run(tree: Path, days: int, pe: float) -> tuple[float, float, str]:
    """(CPU s, wall s, traversal digest) of one profile_level0 run of the code in ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-m", "bench.profile_level0", "--days", str(days), "--pe", str(pe)]
    out = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=False)
    line, dig = _LINE.search(out.stdout), _DIGEST.search(out.stdout)
    if out.returncode != 0 or line is None or dig is None:
        tail = (out.stderr or out.stdout).strip().splitlines()[-3:]
        raise SystemExit(f"bench_versions: the run in {tree} failed: {' | '.join(tail)}")
    return float(line.group(2)), float(line.group(1)), dig.group(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rev", help="git revision to compare this tree with, e.g. f9d835f")
    ap.add_argument("days", nargs="?", type=int, default=20)
    ap.add_argument("rounds", nargs="?", type=int, default=3)
    ap.add_argument("--pe", type=float, default=0.95)
    ap.add_argument("--write", action="store_true", help="write section versions")
    args = ap.parse_args()
    if args.days < 1 or args.rounds < 1:
        raise SystemExit("bench_versions: DAYS and ROUNDS must be >= 1")
    git = ["git", "-C", str(ROOT)]
    found = subprocess.run([*git, "rev-parse", "--short", f"{args.rev}^{{commit}}"],
                           capture_output=True, text=True, check=False)  # fmt: skip
    if found.returncode != 0:
        raise SystemExit(f"bench_versions: {args.rev!r} is not a revision of this repository")
    rev = found.stdout.strip()
    here = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()  # fmt: skip
    dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"],
                           capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
    this = f"{here}{' + uncommitted changes' if dirty else ''}"
    runs: dict[str, list[tuple[float, float, str]]] = {"old": [], "new": []}
    # a SIGTERM unwinds like Ctrl-C, so the worktree and its folder are removed
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with tempfile.TemporaryDirectory(prefix="hierctl-rev-") as tmp:
        tree = Path(tmp) / rev
        subprocess.run([*git, "worktree", "add", "--detach", "-q", str(tree), rev], check=True)
        try:
            for r in range(args.rounds):
                for name, where in (("old", tree), ("new", ROOT)):
                    cpu, wall, dig = timed_run(where, args.days, args.pe)
                    runs[name].append((cpu, wall, dig))
                    label = rev if name == "old" else this
                    print(f"round {r + 1} {label}: CPU {cpu:.1f} s, wall {wall:.1f} s, "
                          f"digest {dig}", flush=True)  # fmt: skip
        finally:
            subprocess.run([*git, "worktree", "remove", "--force", str(tree)], check=False)
    best = {k: min(v) for k, v in runs.items()}
    ratio = best["old"][0] / best["new"][0]
    same = {d for *_, d in runs["old"]} == {d for *_, d in runs["new"]}
    print(f"CPU {rev} / this tree: {ratio:.2f}x (lowest of {args.rounds}); "
          f"the same run (digests): {same}")  # fmt: skip
    if not args.write:
        return
    rows = "\n".join(
        f"| {rev if k == 'old' else this} | {', '.join(f'{c:.1f}' for c, _, _ in v)} | "
        f"{min(v)[0]:.1f} | {', '.join(sorted({d for *_, d in v}))} |"
        for k, v in runs.items()
    )
    md = f"""## Two versions side by side (bench/bench_versions.py)

{machine_line()}

The `paper` preset, {args.days} days, seed 0, P_E {args.pe}, traces off
(`bench/profile_level0.py`), run alternately in revision {rev}'s tree and in this one, each in a
process of its own, {args.rounds} round(s). Equal digests: every traversal the same (executed
time and energy, α̂, plan, fallbacks).

| code | CPU per round [s] | lowest [s] | traversal digest |
|---|---|---|---|
{rows}

CPU ratio {rev} / this tree: **{ratio:.2f}×**; the same run: {same}.

Reproduce: `.venv/bin/python -m bench.bench_versions {rev} {args.days} {args.rounds} --write`.
"""
    write_section("versions", md)


if __name__ == "__main__":
    main()
