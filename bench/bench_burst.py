"""A burst of creations against a real server: N concurrent POST /runs and R readers.

Run: .venv/bin/python -m bench.bench_burst [--writes 300] [--readers 20] [--no-write]

Starts ``hierctl serve`` (uvicorn on 127.0.0.1, SQLite in a temp dir, one run worker) once
per configuration, then fires all writes at once (1-day runs of the tiny test world, each
with its own seed) while the readers loop on ``GET /runs``. Per configuration: the answers
by status, whether the stored runs are exactly the 202s, and write and read latency
(p50 / p99). Configurations: the service's defaults (the write line, app/admission.py) and
"no line" (concurrency 1000: every write goes straight to the database pool, as before issue
34; the pool's timeout is a 503 now, no longer a 500). Writes section ``burst`` of
docs/benchmarks.md. Loopback only.
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx
import numpy as np

from bench._report import machine_line, write_section
from tests.app.conftest import Server
from tests.worlds import TINY_RUN

CONFIGS = {
    "defaults (write line 8, wait 10 s; pool 10 + 10, 10 s)": {},
    "a shorter line (write line 4, wait 10 s)": {"HIERCTL_WRITE_CONCURRENCY": "4"},
    "no line (concurrency 1000; pool 10 + 10, 10 s)": {"HIERCTL_WRITE_CONCURRENCY": "1000"},
}


async def _burst(base: str, writes: int, readers: int) -> dict:
    limits = httpx.Limits(max_connections=writes + readers, max_keepalive_connections=0)
    async with httpx.AsyncClient(base_url=base, timeout=300.0, limits=limits) as c:
        stop = asyncio.Event()
        reads: list[float] = []
        read_codes: Counter[int] = Counter()

        async def reader() -> None:
            while not stop.is_set():
                t0 = time.monotonic()
                r = await c.get("/runs", params={"limit": 5})
                reads.append(time.monotonic() - t0)
                read_codes[r.status_code] += 1

        async def write(seed: int) -> tuple[int, int, float]:
            t0 = time.monotonic()
            r = await c.post("/runs", json={**TINY_RUN, "days": 1, "seed": seed})
            return seed, r.status_code, time.monotonic() - t0

        tasks = [asyncio.create_task(reader()) for _ in range(readers)]
        t0 = time.monotonic()
        answers = await asyncio.gather(*(write(1000 + i) for i in range(writes)))
        wall = time.monotonic() - t0
        stop.set()
        await asyncio.gather(*tasks)
    return {"answers": answers, "reads": reads, "read_codes": read_codes, "wall": wall}


def measure(env: dict[str, str], writes: int, readers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        srv = Server(Path(tmp), run_workers=1, env=env).start()
        try:
            out = asyncio.run(_burst(f"{srv.url}/api/v1", writes, readers))
            stored = {s for (s,) in srv.query("SELECT seed FROM runs WHERE seed >= 1000")}
        finally:
            srv.stop()
    accepted = {s for s, code, _ in out["answers"] if code == 202}
    out["codes"] = Counter(code for _, code, _ in out["answers"])
    out["exact"] = stored == accepted
    return out


def _p(xs: list[float], q: float) -> str:
    return f"{np.percentile(xs, q):.2f}" if xs else "—"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--writes", type=int, default=300)
    ap.add_argument("--readers", type=int, default=20)
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    rows = []
    for name, env in CONFIGS.items():
        m = measure(env, args.writes, args.readers)
        lat = [t for _, _, t in m["answers"]]
        codes = ", ".join(f"{n} × {c}" for c, n in sorted(m["codes"].items()))
        reads = ", ".join(f"{n} × {c}" for c, n in sorted(m["read_codes"].items()))
        row = (
            f"| {name} | {codes} | {'yes' if m['exact'] else 'NO'} | {_p(lat, 50)} / "
            f"{_p(lat, 99)} | {reads} | {_p(m['reads'], 50)} / {_p(m['reads'], 99)} | "
            f"{m['wall']:.1f} |"
        )
        print(row, flush=True)
        rows.append(row)
    md = "\n".join(
        [
            "## A burst of creations (bench/bench_burst.py)",
            "",
            machine_line(),
            "",
            f"{args.writes} concurrent `POST /runs` (1-day runs of the tiny test world) and "
            f"{args.readers} readers looping on `GET /runs` against `hierctl serve` on "
            "127.0.0.1 (SQLite, one run worker). *Exact*: the stored runs are exactly the "
            "202s (every 503 stored nothing).",
            "",
            "| configuration | writes answered | exact | write latency p50 / p99 [s] | "
            "reads answered | read latency p50 / p99 [s] | burst wall [s] |",
            "|---|---|---|---|---|---|---|",
            *rows,
            "",
            "Reproduce: `.venv/bin/python -m bench.bench_burst`.",
        ]
    )
    if not args.no_write:
        write_section("burst", md)


if __name__ == "__main__":
    main()
