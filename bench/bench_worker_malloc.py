"""A run's cost in a Dask worker under Dask's allocator setting and under hierctl's (issue 19).

Run: .venv/bin/python -m bench.bench_worker_malloc [DAYS] [ROUNDS] [--write]
(``--write``: section `worker-malloc` of docs/benchmarks.md)

Dask's nanny starts each worker with ``MALLOC_TRIM_THRESHOLD_=65536``, which also freezes
glibc's mmap threshold at 128 KiB; ``app.execution.cluster.connect`` raises both thresholds on every
worker (``set_malloc_thresholds``). Here the same `paper` run (seed 0, P_E 0.95, no traces)
executes as a Dask task on a fresh embedded cluster of one worker, alternately without and
with that setting (each cluster warmed up by a 1-day run first). Per run: user and system
CPU time and minor page faults of the worker (``getrusage``), and the traversal digest of
bench/profile_level0.py (equal digests: the same run). The ratio compares each variant's
lowest total CPU time.
"""

from __future__ import annotations

import argparse
import statistics
import sys

from distributed import Client

from app.execution.cluster import MMAP_THRESHOLD, _MallocThresholds, embedded_cluster
from bench._report import machine_line, write_section

VARIANTS = {"dask": "Dask's default (trim 64 KiB, mmap threshold frozen at 128 KiB)",
            "hierctl": f"hierctl's (mmap {MMAP_THRESHOLD >> 20} MiB, trim twice that)"}  # fmt: skip


def paper_run(days: int) -> tuple[float, float, int, str]:
    """In the worker: (user s, system s, minor faults, digest) of one paper run."""
    import resource

    from bench.profile_level0 import digest
    from sim.engine import run
    from sim.presets import preset

    cfg = preset("paper").with_overrides(days=days, seed=0, p_e=0.95, record_traces=False)
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    res = run(cfg)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
    return (r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime,
            r1.ru_minflt - r0.ru_minflt, digest(res))  # fmt: skip


def measure(variant: str, days: int) -> tuple[float, float, int, str]:
    with embedded_cluster(1) as cluster, Client(cluster) as client:
        if variant == "hierctl":
            client.register_plugin(_MallocThresholds(), name="hierctl-malloc-thresholds")
        client.submit(paper_run, 1, pure=False).result()
        return client.submit(paper_run, days, pure=False).result()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("days", nargs="?", type=int, default=5)
    ap.add_argument("rounds", nargs="?", type=int, default=3)
    ap.add_argument("--write", action="store_true", help="write section worker-malloc")
    args = ap.parse_args(argv)
    rows: dict[str, list[tuple[float, float, int, str]]] = {v: [] for v in VARIANTS}
    for r in range(args.rounds):
        for v in VARIANTS:
            rows[v].append(measure(v, args.days))
            u, s, f, d = rows[v][-1]
            print(f"round {r + 1} {v:8s} user {u:6.2f} s  system {s:5.2f} s  "
                  f"faults {f:7d}  digest {d}", flush=True)  # fmt: skip
    best = {v: min(u + s for u, s, _, _ in rows[v]) for v in VARIANTS}
    system = {v: statistics.median(s for _, s, _, _ in rows[v]) for v in VARIANTS}
    cpu = statistics.median(u + s for u, s, _, _ in rows["dask"])
    same = len({d for v in VARIANTS for *_, d in rows[v]}) == 1
    ratio = best["dask"] / best["hierctl"]
    saved = system["dask"] - system["hierctl"]
    # user time varies by more than the effect between rounds on a shared machine; the system
    # time (the kernel's page faults and maps) is the direct, steady part of it
    summary = (
        f"System time per run, median: {system['dask']:.2f} → {system['hierctl']:.2f} s, "
        f"{saved:.2f} s saved = {100 * saved / cpu:.1f} % of the median run's CPU under Dask's "
        f"setting; total CPU, best of each, Dask's / hierctl's = {ratio:.3f} (user time varies "
        f"by more than that between rounds here); "
        f"{'the same run in every execution' if same else 'THE RUNS DIFFER'}."
    )
    print(summary)
    if not args.write:
        return
    lines = [
        "## A run in a Dask worker: the allocator's thresholds (bench/bench_worker_malloc.py)",
        "",
        machine_line(),
        "",
        f"`paper` preset, {args.days} days, seed 0, P_E 0.95, as a Dask task on a fresh embedded "
        "cluster of one worker (warmed up by a 1-day run), the two settings alternating, "
        f"{args.rounds} rounds. CPU of the worker process during the run (`getrusage`).",
        "",
        "| worker allocator | user [s] | system [s] | minor page faults | traversal digest |",
        "|---|---|---|---|---|",
    ]
    for v, label in VARIANTS.items():
        for u, s, f, d in rows[v]:
            lines.append(f"| {label} | {u:.2f} | {s:.2f} | {f:,} | `{d}` |")
    lines += [
        "",
        summary,
        "",
        f"Reproduce: `.venv/bin/python -m bench.bench_worker_malloc {args.days} {args.rounds} "
        "--write`.",
    ]
    write_section("worker-malloc", "\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
