"""API latency: the trace and days endpoints of a stored 20-day run while two runs execute.

Starts ``hierctl serve`` (real uvicorn, SQLite in a temp dir, an embedded Dask cluster of 2
run workers), stores a 20-day run, then times GET /days and GET /trace of that run, first idle,
then while two other 20-day runs execute as Dask tasks. Writes section ``api`` of
docs/benchmarks.md.

    .venv/bin/python bench/bench_api.py            # paper preset (about 3-5 min)
    .venv/bin/python bench/bench_api.py --preset small --requests 10 --no-write   # quick look
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench._report import machine_line, write_section  # noqa: E402


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(
    data_dir: Path, run_workers: int, nice: int = 0, settings: dict[str, str] | None = None
) -> tuple[subprocess.Popen, str]:
    """``hierctl serve`` on a free port, with ``HIERCTL_*`` ``settings`` (none of ours
    inherited); (its process, its URL) once /healthz answers."""
    port = _port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("HIERCTL_")}
    env["HIERCTL_RUN_WORKER_NICE"] = str(nice)
    env.update(settings or {})
    cmd = [
        sys.executable,
        "-m",
        "app.cli",
        "serve",
        "--port",
        str(port),
        "--data-dir",
        str(data_dir),
        "--run-workers",
        str(run_workers),
        "--log-level",
        "warning",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    url = f"http://127.0.0.1:{port}"
    for _ in range(600):
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            time.sleep(0.1)
    proc.kill()
    raise RuntimeError("server did not start")


def wait(c: httpx.Client, run_id: int, done=lambda r: r["status"] not in ("queued", "running")):
    while not done(r := c.get(f"/runs/{run_id}").json()):
        time.sleep(0.5)
    return r


def measure(c: httpx.Client, paths: dict[str, tuple[str, dict]], n: int) -> dict[str, np.ndarray]:
    """``n`` timed requests per path, interleaved; latency in ms."""
    out: dict[str, list[float]] = {k: [] for k in paths}
    for _ in range(n):
        for name, (path, params) in paths.items():
            t0 = time.perf_counter()
            r = c.get(path, params=params)
            dt = time.perf_counter() - t0
            r.raise_for_status()
            out[name].append(dt * 1000)
    return {k: np.asarray(v) for k, v in out.items()}


def under_load(c, body, paths, n, load, label):
    """Latency while two more runs of ``body`` execute; cancels them afterwards (a run
    that finished before the end is cancelled no more: its status is reported)."""
    ids = [c.post("/runs", json={**body, "seed": s}).json()["id"] for s in (1, 2)]
    for lid in ids:  # not queued any more (a short run may be over before we look)
        wait(c, lid, lambda r: r["status"] != "queued")
    load[label] = os.getloadavg()[0]
    out = measure(c, paths, n)
    states = [c.get(f"/runs/{lid}").json() for lid in ids]
    note = (
        all(s["status"] == "running" for s in states),
        [s["progress"]["days_done"] for s in states],
    )
    for lid in ids:
        c.post(f"/runs/{lid}/cancel")
    for lid in ids:
        wait(c, lid)
    return out, note


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--days", type=int, default=20)
    ap.add_argument("--requests", type=int, default=100, help="Timed requests per endpoint.")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(Path(tmp), run_workers=2)
        try:
            with httpx.Client(base_url=f"{url}/api/v1", timeout=60) as c:
                t0 = time.perf_counter()
                body = {"preset": args.preset, "days": args.days, "seed": 0}
                rid = c.post("/runs", json=body).json()["id"]
                run = wait(c, rid)
                stored_s = time.perf_counter() - t0
                assert run["status"] == "succeeded", run
                # the longest trace of the last day
                last = args.days
                steps = {
                    v["vehicle"]: c.get(
                        f"/runs/{rid}/days/{last}/vehicles/{v['vehicle']}/trace",
                        params={"fields": "t", "max_points": 2},
                    ).json()["n_steps"]
                    for v in c.get(f"/runs/{rid}/days").json()[-1]["vehicles"]
                }
                veh = max(steps, key=steps.get)
                n_steps = steps[veh]
                trace = f"/runs/{rid}/days/{last}/vehicles/{veh}/trace"
                paths = {
                    "GET days (all days)": (f"/runs/{rid}/days", {}),
                    "GET trace (full, JSON)": (trace, {}),
                    "GET trace (soc, 500 points)": (trace, {"fields": "soc", "max_points": 500}),
                    "GET trace (full, CSV)": (trace, {"format": "csv"}),
                }
                measure(c, paths, 3)  # warm-up
                load = {"idle": os.getloadavg()[0]}
                idle = measure(c, paths, args.requests)
                busy0, notes0 = under_load(c, body, paths, args.requests, load, "nice 0")
        finally:
            proc.terminate()
            proc.wait(timeout=60)
        # the same stored run, served by a server whose run workers are niced
        proc, url = start_server(Path(tmp), run_workers=2, nice=10)
        try:
            with httpx.Client(base_url=f"{url}/api/v1", timeout=60) as c:
                measure(c, paths, 3)
                busy10, notes10 = under_load(c, body, paths, args.requests, load, "nice 10")
        finally:
            proc.terminate()
            proc.wait(timeout=60)
    rows = []
    for name in paths:
        cells = [name]
        for series in (idle, busy0, busy10):
            a = series[name]
            cells += [f"{np.percentile(a, 50):.1f}", f"{np.percentile(a, 99):.1f}"]
        rows.append("| " + " | ".join(cells) + " |")
    loads = ", ".join(f"{k} {v:.1f}" for k, v in load.items())
    md = "\n".join(
        [
            "## API latency (bench/bench_api.py)",
            "",
            machine_line(),
            "",
            f"Real uvicorn (`hierctl serve`, 1 server process, an embedded Dask cluster of 2 "
            "run workers), SQLite in WAL "
            f"mode. Stored run: preset `{args.preset}`, {args.days} days, seed 0 (stored in "
            f"{stored_s:.0f} s); the trace is vehicle {veh} on day {args.days} ({n_steps} "
            f"steps). {args.requests} requests per endpoint, interleaved, one client. 'busy' = "
            f"while two other {args.days}-day runs execute as Dask tasks (still running at the "
            f"end of the measurement, days done then: nice 0 {notes0}, nice 10 {notes10}), with "
            f"the run workers at niceness 0 (the default) or 10 (`HIERCTL_RUN_WORKER_NICE`). "
            f"1-min load average at each phase: {loads} (the machine is shared: anything above "
            f"the server's own processes is another job). Milliseconds.",
            "",
            "| endpoint | idle p50 | idle p99 | busy p50 | busy p99 | busy p50 (nice 10) "
            "| busy p99 (nice 10) |",
            "|---|---|---|---|---|---|---|",
            *rows,
        ]
    )
    print(md)
    if not args.no_write:
        write_section("api", md)


if __name__ == "__main__":
    main()
