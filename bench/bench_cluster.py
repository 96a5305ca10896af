"""Dask's cost per run, against the engine called directly, and the cluster's throughput.

Part 1 (overhead): one `paper` run (seed 0) executed three ways, alternating in ROUNDS rounds:
(a) ``sim.engine.run`` in-process (the engine alone, no database); (b) ``execute_run`` called
in-process on a fresh SQLite file (engine + the day-by-day commits); (c) the same stored run as
a Dask task on an embedded cluster of 1 worker (started beforehand, timed apart). (c)/(b) − 1
is Dask's overhead, (b)/(a) − 1 the database's share. The machine is shared and noisy, so the
figures are ratios of variants measured side by side, each variant's best of its rounds.

Part 2 (throughput): RUNS `small` runs (seeds 0..RUNS-1) on embedded clusters of 1 and of 2
workers: wall time from submission to the last one finished, runs per minute, speed-up.

Every execution gets its own fresh, migrated SQLite file and run row (created untimed), and
every variant must serve the same customers per day (the runs are deterministic): a mismatch
is reported and nothing is written.

Run: .venv/bin/python -m bench.bench_cluster [--days 20] [--rounds 2] [--runs 8] [--no-write]
(writes section `cluster` of docs/benchmarks.md; ``--days 2 --rounds 1 --no-write``: a smoke run)
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from distributed import Client
from sqlalchemy import select

from app.db.migrate import upgrade
from app.db.models import DayRow, RunRow
from app.db.session import make_engine, make_session_factory
from app.execution.cluster import connect
from app.execution.runner import WorkerConfig, execute_run
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings
from bench._report import machine_line, write_section
from sim.engine import run
from sim.presets import preset

OVERHEAD_TARGET = 0.02  # Dask's share of a run's wall time, (c)/(b) − 1
VARIANTS = ("a", "b", "c")
LABELS = {
    "a": "(a) `sim.engine.run` in-process, no database",
    "b": "(b) `execute_run` in-process, SQLite",
    "c": "(c) `execute_run` as a Dask task, 1 worker",
}


@dataclass
class Outcome:
    """One execution: wall time as the caller saw it, and what it computed."""

    wall_s: float
    served: list[int]  # customers served per day: the determinism check
    in_task_s: float | None = None  # claim → finish, from the run row (b, c)
    engine_s: float | None = None  # Σ of the days' engine wall time, from the day rows (b, c)


def _warm_up() -> float:
    """A 1-day `small` run, untimed, in each process before it runs a timed variant: imports
    and first-call set-up (solver plugins, caches) would otherwise land in one variant only."""
    t0 = time.perf_counter()
    run(preset("small").with_overrides(days=1, record_traces=False))
    return time.perf_counter() - t0


def stored_runs(tmp: Path, name: str, preset_name: str, seeds: Sequence[int], days: int
                ) -> tuple[str, list[int]]:  # fmt: skip
    """A fresh migrated SQLite file holding one queued run per seed (not timed): a run
    executes on an empty database, as a first run of a new server does."""
    url = f"sqlite:///{tmp / name}.db"
    upgrade(url)
    db = make_engine(url)
    try:
        with make_session_factory(db).begin() as s:
            ids = [
                create_run(s, RunCreate(preset=preset_name, seed=seed, days=days), Settings()).id
                for seed in seeds
            ]
    finally:
        db.dispose()
    return url, ids


def read_back(url: str, run_id: int, wall_s: float) -> Outcome:
    """What the task stored: served per day, its own duration and its engine time."""
    db = make_engine(url)
    try:
        with make_session_factory(db)() as s:
            row = s.get(RunRow, run_id)
            assert row is not None
            if row.status != "succeeded":
                raise RuntimeError(f"run {run_id}: {row.status}: {row.error}")
            days = s.execute(
                select(DayRow.customers_served, DayRow.wall_s)
                .where(DayRow.run_id == run_id)
                .order_by(DayRow.day)
            ).all()
            in_task = (
                (row.finished_at - row.started_at).total_seconds()
                if row.finished_at and row.started_at
                else None
            )
    finally:
        db.dispose()
    return Outcome(wall_s, [d.customers_served for d in days], in_task, sum(d.wall_s for d in days))


def one_variant(variant: str, client: Client, tmp: Path, tag: str, days: int) -> Outcome:
    """Execute the `paper` run (seed 0, ``days`` days) as ``variant``; only the execution is
    timed (the database and its run row are made before the clock starts)."""
    if variant == "a":
        cfg = preset("paper").with_overrides(seed=0, days=days)
        t0 = time.perf_counter()
        res = run(cfg)
        return Outcome(time.perf_counter() - t0, res.served_per_day())
    url, (run_id,) = stored_runs(tmp, f"{variant}-{tag}", "paper", [0], days)
    t0 = time.perf_counter()
    if variant == "b":
        status = execute_run(run_id, WorkerConfig(url))
    else:
        status = client.submit(execute_run, run_id, WorkerConfig(url), pure=False).result()
    wall = time.perf_counter() - t0
    if status != "succeeded":
        raise RuntimeError(f"variant {variant}: execute_run returned {status!r}")
    return read_back(url, run_id, wall)


def overhead(tmp: Path, days: int, rounds: int) -> dict:
    """Part 1: the three variants, rotated each round so none always runs first or last."""
    _warm_up()
    t0 = time.perf_counter()
    with connect(None, workers=1) as client:
        client.wait_for_workers(1)
        start_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        client.submit(_warm_up, pure=False).result()
        worker_warm_s = time.perf_counter() - t0
        out: dict[str, list[Outcome]] = {v: [] for v in VARIANTS}
        for r in range(rounds):
            k = r % len(VARIANTS)
            for v in VARIANTS[k:] + VARIANTS[:k]:
                o = one_variant(v, client, tmp, f"r{r}", days)
                out[v].append(o)
                print(f"round {r + 1} {v}: wall {o.wall_s:.2f} s, served {o.served}", flush=True)
            b, c, a = out["b"][-1].wall_s, out["c"][-1].wall_s, out["a"][-1].wall_s
            print(f"round {r + 1}: Dask (c)/(b) - 1 = {100 * (c / b - 1):+.1f} %, "
                  f"database (b)/(a) - 1 = {100 * (b / a - 1):+.1f} %", flush=True)  # fmt: skip
    return {"runs": out, "start_s": start_s, "worker_warm_s": worker_warm_s}


def throughput(tmp: Path, days: int, rounds: int, n_runs: int) -> dict:
    """Part 2: ``n_runs`` `small` runs on clusters of 1 and 2 workers, alternating per round;
    cluster start and warm-up are outside the timed span (submission → all finished)."""
    walls: dict[int, list[float]] = {1: [], 2: []}
    busy: dict[int, list[float]] = {1: [], 2: []}  # Σ in-task time / wall: achieved parallelism
    engine: dict[int, list[float]] = {1: [], 2: []}  # mean engine time per run: CPU contention
    starts: dict[int, list[float]] = {1: [], 2: []}
    loads: dict[int, list[float]] = {1: [], 2: []}
    served: dict[int, list[list[int]]] = {}
    for r in range(rounds):
        for workers in (1, 2) if r % 2 == 0 else (2, 1):
            url, ids = stored_runs(tmp, f"tp{workers}-r{r}", "small", range(n_runs), days)
            t0 = time.perf_counter()
            with connect(None, workers=workers) as client:
                client.wait_for_workers(workers)
                starts[workers].append(time.perf_counter() - t0)
                addrs = list(client.scheduler_info()["workers"])
                client.gather([client.submit(_warm_up, workers=[a], pure=False) for a in addrs])
                loads[workers].append(os.getloadavg()[0])
                t0 = time.perf_counter()
                futures = [
                    client.submit(execute_run, rid, WorkerConfig(url), pure=False) for rid in ids
                ]
                statuses = client.gather(futures)
                wall = time.perf_counter() - t0
            if any(s != "succeeded" for s in statuses):
                raise RuntimeError(f"{workers} worker(s): {statuses}")
            outs = [read_back(url, rid, wall) for rid in ids]
            for seed, o in enumerate(outs):
                served.setdefault(seed, []).append(o.served)
            walls[workers].append(wall)
            busy[workers].append(sum(o.in_task_s or 0.0 for o in outs) / wall)
            engine[workers].append(sum(o.engine_s or 0.0 for o in outs) / len(outs))
            print(f"round {r + 1}, {workers} worker(s): {n_runs} runs in {wall:.2f} s "
                  f"({60 * n_runs / wall:.1f} runs/min, Σ run time / wall "
                  f"{busy[workers][-1]:.2f})", flush=True)  # fmt: skip
    return {"walls": walls, "busy": busy, "engine": engine, "starts": starts, "loads": loads,
            "served": served}  # fmt: skip


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %"


def report(part1: dict, part2: dict, args: argparse.Namespace, agree: bool) -> str:
    """The section's markdown (also printed)."""
    runs: dict[str, list[Outcome]] = part1["runs"]
    best = {v: min(runs[v], key=lambda o: o.wall_s) for v in VARIANTS}
    a, b, c = (best[v].wall_s for v in VARIANTS)
    dask, dbase = c / b - 1, b / a - 1
    per_round = ", ".join(
        _pct(oc.wall_s / ob.wall_s - 1) for ob, oc in zip(runs["b"], runs["c"], strict=True)
    )
    db_round = ", ".join(
        _pct(ob.wall_s / oa.wall_s - 1) for oa, ob in zip(runs["a"], runs["b"], strict=True)
    )
    f = lambda x: "–" if x is None else f"{x:.2f}"  # noqa: E731
    lines = [
        "## Dask cluster (bench/bench_cluster.py)",
        "",
        machine_line(),
        "",
        f"### Dask's overhead per run ({args.days}-day `paper` run, seed 0)",
        "",
        f"The same deterministic run three ways, {args.rounds} round(s), the variants rotated "
        "each round (a b c, b c a, …); the table keeps each variant's fastest round and lists "
        "all of them. (b) and (c) execute a run row of their own on a fresh, migrated SQLite "
        "file (created untimed); (c) is `client.submit(execute_run, …).result()` on an "
        "embedded `LocalCluster` of 1 worker process (1 thread), started before the rounds. "
        "Every process ran a 1-day `small` run first (imports, solver set-up), untimed. "
        "*in task* = the run row's claim → finish; *engine* = Σ of the days' engine time "
        "(`days.wall_s`); the rest of (b) is the database and the history restore.",
        "",
        "| variant | wall [s] | rounds [s] | in task [s] | engine [s] | / (a) |",
        "|---|---|---|---|---|---|",
    ]
    for v in VARIANTS:
        o = best[v]
        each = ", ".join(f"{x.wall_s:.2f}" for x in runs[v])
        lines.append(
            f"| {LABELS[v]} | {o.wall_s:.2f} | {each} | {f(o.in_task_s)} | {f(o.engine_s)} | "
            f"{o.wall_s / a:.3f} |"
        )
    # the noise: how far one variant's own rounds lie apart (the same computation each time)
    spread = max(max(x.wall_s for x in runs[v]) / min(x.wall_s for x in runs[v]) - 1
                 for v in ("b", "c"))  # fmt: skip
    if spread > OVERHEAD_TARGET and abs(dask) < spread:
        verdict = (
            f"not resolved: one variant's own rounds differ by up to {_pct(spread)} on this "
            "shared machine, more than the target and the difference measured"
        )
    else:
        verdict = "met" if dask <= OVERHEAD_TARGET else "MISSED"
    lines += [
        "",
        f"**Dask's overhead** (c)/(b) − 1 = {_pct(dask)} (best of each; per round: {per_round}); "
        f"target ≤ {100 * OVERHEAD_TARGET:.0f} %: {verdict}. **The database's share** "
        f"(b)/(a) − 1 = {_pct(dbase)} (per round: {db_round}). Cluster start (not in the "
        f"table): {part1['start_s']:.1f} s, then the worker's first task (imports and the "
        f"1-day warm-up run) {part1['worker_warm_s']:.1f} s. Served customers per day "
        f"{'identical in every variant and round' if agree else 'DIFFER between executions'}: "
        f"{runs['a'][0].served}.",
    ]
    walls, busy = part2["walls"], part2["busy"]
    n = args.runs
    lines += [
        "",
        f"### Throughput: {n} `small` runs of {args.days} days (seeds 0–{n - 1})",
        "",
        "Embedded clusters of 1 and of 2 worker processes (1 thread each), one fresh SQLite "
        "file per cluster shared by its runs, clusters started and warmed up (a 1-day run per "
        "worker) before the clock starts; wall = submission of all runs → the last one "
        f"finished; {args.rounds} round(s), the cluster sizes alternating, best shown. "
        "*Σ run / wall* = the runs' claim → finish summed over the wall time (the parallelism "
        "achieved); *engine / run* = the mean of a run's Σ days' engine time (it grows when "
        "the workers compete for the cores). Load = 1-min load average just before the runs "
        "(the machine is shared: anything above the workers is another job).",
        "",
        "| workers | wall [s] | rounds [s] | runs/min | Σ run / wall | engine / run [s] | "
        "cluster start [s] | load |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for w in (1, 2):
        i = min(range(len(walls[w])), key=walls[w].__getitem__)
        each = ", ".join(f"{x:.2f}" for x in walls[w])
        lines.append(
            f"| {w} | {walls[w][i]:.2f} | {each} | {60 * n / walls[w][i]:.1f} | "
            f"{busy[w][i]:.2f} | {part2['engine'][w][i]:.2f} | {part2['starts'][w][i]:.1f} | "
            f"{part2['loads'][w][i]:.1f} |"
        )
    speedup = min(walls[1]) / min(walls[2])
    lines += [
        "",
        f"Speed-up 2 workers vs 1: {speedup:.2f}× (on {os.cpu_count()} cores). Served per day "
        f"per seed {'identical on 1 and 2 workers in every round' if agree else 'DIFFER'}.",
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_cluster --days {args.days} "
        f"--rounds {args.rounds} --runs {n}`.",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--days", type=int, default=20, help="Days per run (both parts).")
    ap.add_argument("--rounds", type=int, default=2, help="Rounds of each part; best kept.")
    ap.add_argument("--runs", type=int, default=8, help="`small` runs in the throughput part.")
    ap.add_argument("--no-write", action="store_true", help="Print only; leave docs alone.")
    args = ap.parse_args(argv)
    if min(args.days, args.rounds, args.runs) < 1:
        ap.error("--days, --rounds and --runs must be ≥ 1")
    with tempfile.TemporaryDirectory(prefix="bench-cluster-") as tmp:
        part1 = overhead(Path(tmp), args.days, args.rounds)
        part2 = throughput(Path(tmp), args.days, args.rounds, args.runs)
    served1 = [o.served for outs in part1["runs"].values() for o in outs]
    agree = all(s == served1[0] for s in served1) and all(
        all(s == per_seed[0] for s in per_seed) for per_seed in part2["served"].values()
    )
    md = report(part1, part2, args, agree)
    print(md)
    if not agree:
        print("served counts differ between executions: not written", file=sys.stderr)
        return 1
    if not args.no_write:
        write_section("cluster", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
