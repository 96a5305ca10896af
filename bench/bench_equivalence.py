"""The equivalence gate: the reference study re-run on this tree, compared with the stored one.

Run:
  .venv/bin/python -m bench.bench_equivalence [--seeds 0-49] [--jobs 2 | --scheduler URL]
  .venv/bin/python -m bench.bench_equivalence --record out/reference/study.json

The first form runs the reference's study (preset, days, P_E, re-plan modes; its seeds or a
subset) with ``hierctl study`` into a fresh SQLite file under ``--out``, then
``hierctl study compare`` of that study (A) against ``tests/data/reference_study.json.gz``
(B), and writes section ``equivalence`` of docs/benchmarks.md: the table, the verdict, this
commit and machine, and the BLAS kernel variables of the environment (never set here: to
check another kernel, run it under ``OPENBLAS_CORETYPE=…`` by hand). A change that moves
fixed-seed results is accepted when this says equivalent (exit 0).

The second form records a finished study's study.json as the reference: its spec and per-run
rows (what ``compare`` pairs), the commit and the machine; gzip'd, a few tens of kB.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import platform
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path

from bench._report import machine_line, write_section

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "reference_study.json.gz"
_ROW_FIELDS = (
    "population", "seed", "p_e", "replan", "status", "days_done", "n_vehicles",
    "served_per_day", "planned_per_day", "failures_per_day", "strands_per_day",
    "failed_vehicle_days", "first_failure_day", "unreachable_day1", "level0", "wall_s",
)  # fmt: skip


def _git(*args: str) -> str:
    out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
    return out.stdout.strip()


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _kernel_env() -> str:
    found = {k: v for k, v in os.environ.items() if k.startswith("OPENBLAS_")}
    return ", ".join(f"{k}={v}" for k, v in sorted(found.items())) or "no OPENBLAS_* set"


def record(study_json: Path, path: Path = REFERENCE, commit: str | None = None) -> Path:
    """Write ``study_json`` (hierctl study's output) as the reference study."""
    data = json.loads(study_json.read_text())
    dirty = (
        " (work tree with changes)" if _git("status", "--porcelain", "--untracked-files=no") else ""
    )
    ref = {
        "study": "reference",
        "commit": (commit or _git("rev-parse", "HEAD")) + dirty,
        "machine": f"{_cpu()}, {os.cpu_count()} cores, {platform.system()} "
        f"{platform.machine()}, Python {platform.python_version()}; {_kernel_env()}",
        "recorded_at": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "span_s": data.get("span_s"),
        "workers": data.get("workers"),
        "spec": data["spec"],
        "runs": [{k: r.get(k) for k in _ROW_FIELDS} for r in data["runs"]],
    }
    body = json.dumps(ref, sort_keys=True, separators=(",", ":")).encode()
    path.write_bytes(gzip.compress(body, mtime=0))
    return path


def _seeds_text(seeds: list[int]) -> str:
    return (
        f"{seeds[0]}-{seeds[-1]}"
        if seeds == list(range(seeds[0], seeds[-1] + 1))
        else (",".join(map(str, seeds)))
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--record", type=Path, help="write this study.json as the reference")
    p.add_argument("--commit", help="with --record: the commit the study ran (default HEAD)")
    p.add_argument("--reference", type=Path, default=REFERENCE)
    p.add_argument("--seeds", help="a subset of the reference's seeds (e.g. 0-19)")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--scheduler", help="an existing Dask scheduler (tcp://HOST:8786)")
    p.add_argument("--out", type=Path, default=Path("out/equivalence"))
    p.add_argument("--label", default="this tree", help="what A is, for the section")
    p.add_argument(
        "--config",
        type=Path,
        help="JSON/TOML overrides for A on top of the reference's config (e.g. "
        "level0.batch_solver); the config difference is then allowed",
    )
    p.add_argument("--section", default="equivalence", help="docs/benchmarks.md section")
    p.add_argument("--no-write", action="store_true", help="do not write docs/benchmarks.md")
    args = p.parse_args(argv)
    if args.record:
        path = record(args.record, args.reference, args.commit)
        print(f"wrote {path} ({path.stat().st_size} bytes)")
        return 0
    ref = json.loads(gzip.decompress(args.reference.read_bytes()))
    spec = ref["spec"]
    seeds = sorted(spec["seeds"])
    if args.seeds:
        from app.schemas.studies import StudyCreate

        wanted = StudyCreate(preset=spec["preset"], seeds=args.seeds).seeds
        if not set(wanted) <= set(seeds):
            sys.exit(f"--seeds {args.seeds}: not all in the reference's seeds")
        seeds = sorted(wanted)
    args.out.mkdir(parents=True, exist_ok=True)
    db = args.out / "equivalence.db"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)  # a fresh study: nothing resumed
    hierctl = [sys.executable, "-m", "app.cli"]
    run = [*hierctl, "study", "--preset", spec["preset"], "--seeds", _seeds_text(seeds),
           "--pe", ",".join(map(str, spec["p_e"])), "--replan", ",".join(spec["replan"]),
           "--out", str(args.out / "study"), "--database-url", f"sqlite:///{db.resolve()}",
           *(["--days", str(spec["days"])] if spec.get("days") else []),
           *(["--scheduler", args.scheduler] if args.scheduler else
             ["--jobs", str(args.jobs)])]  # fmt: skip
    overrides = dict(spec.get("config") or {})
    if args.config:
        from sim.config_file import read_config_file

        overrides = _merged(overrides, read_config_file(args.config))
    if overrides:
        cfg = args.out / "config.json"
        cfg.write_text(json.dumps(overrides))
        run += ["--config", str(cfg)]
    if spec.get("conditioned"):
        run.append("--conditioned")
    t0 = datetime.now(UTC)
    commit = _git("rev-parse", "--short", "HEAD")  # of the code the study runs
    done = subprocess.run(run, cwd=ROOT)
    if done.returncode:
        return done.returncode
    span = (datetime.now(UTC) - t0).total_seconds()
    allowed = [f for f, on in (("grid", len(seeds) < len(spec["seeds"])),
                               ("config", bool(args.config))) if on]  # fmt: skip
    allow = ["--allow-different", ",".join(allowed)] if allowed else []
    cmp = subprocess.run(
        [*hierctl, "study", "compare", str(args.out / "study" / "study.json"),
         str(args.reference), "--out", str(args.out / "compare"), *allow],
        cwd=ROOT, capture_output=True, text=True,
    )  # fmt: skip
    print(cmp.stdout, end="")
    if cmp.returncode not in (0, 1):
        print(cmp.stderr, file=sys.stderr, end="")
        return cmp.returncode
    res = json.loads((args.out / "compare" / "compare.json").read_text())
    if not args.no_write:
        config = overrides if args.config else None
        text = _section(res, ref, args.label, commit, seeds, span, config)
        write_section(args.section, text)
    return cmp.returncode


def _merged(base: dict, extra: dict) -> dict:
    """``extra`` over ``base``, tables merged key by key."""
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _section(
    res: dict,
    ref: dict,
    label: str,
    commit: str,
    seeds: list[int],
    span_s: float,
    config: dict | None,
) -> str:
    from sim.equivalence import summary_lines

    spec = ref["spec"]
    days = spec.get("days") or "the preset's"
    with_config = "" if config is None else f" with config `{json.dumps(config)}`"
    lines = [
        f"## Equivalence with the reference study: {label} (bench/bench_equivalence.py)",
        "",
        machine_line(),
        "",
        f"A = {label}{with_config} (commit `{commit}`, {_cpu()}, "
        f"{_kernel_env()}), re-running the reference's study on seeds "
        f"{_seeds_text(seeds)} × P_E {spec['p_e']} × {spec['replan']} ({spec['preset']}, "
        f"{days} days) in {span_s / 60:.0f} min; B = the reference "
        f"(`tests/data/reference_study.json.gz`: commit `{ref['commit'][:12]}`, "
        f"{ref['machine']}, recorded {ref['recorded_at']}). Paired by world, TOST at the "
        "default margins (docs/equivalence.md).",
        "",
        "```",
        *summary_lines(res, "A", "B"),
        "```",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
