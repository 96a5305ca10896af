"""Load test: readers, run launches and POST /plan against a real server, with locust headless.

Starts ``hierctl serve`` (real uvicorn on 127.0.0.1, SQLite in a temp dir, an embedded Dask
cluster of 2 run workers), stores a short run for the readers, starts two 100-day ``paper``
runs (they execute throughout), then runs locust's users in-process for ``--seconds``:

* readers: run list, a run, its days, a trace (500 points), /healthz;
* launchers: POST /runs of a 2-day ``small`` run, then cancel it (the queue stays short);
* planners: POST /plan on 8 customers and 2 vehicles.

Prints requests, throughput, p50/p99 and failures per request kind, and writes them to
section ``load`` of docs/benchmarks.md. Loopback only, bounded in time; not part of CI.

    .venv/bin/python bench/bench_load.py                  # 2 minutes, 20 users
    .venv/bin/python bench/bench_load.py --seconds 20 --no-write   # quick look
"""

# ruff: noqa: I001  (locust first: it monkey-patches the standard library for gevent)
from __future__ import annotations

import locust

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import gevent
import httpx
from locust import HttpUser, between, task
from locust.env import Environment

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench._report import machine_line, write_section  # noqa: E402
from bench.bench_api import start_server  # noqa: E402
from tests.app.plan_bodies import plan_graph  # noqa: E402

RUN = {"preset": "small", "seed": 1, "days": 2}
BUSY = {"preset": "paper", "days": 100}  # ~40 s alone for 20 days: it outlasts the test
STORED: dict[str, int] = {}


PLAN = {k: v for k, v in plan_graph(8).items() if k != "fleet_size"}


class Reader(HttpUser):
    weight = 8
    wait_time = between(0.2, 0.5)

    @task(3)
    def runs(self) -> None:
        self.client.get("/api/v1/runs?limit=20", name="GET /runs")

    @task(2)
    def one_run(self) -> None:
        self.client.get(f"/api/v1/runs/{STORED['id']}", name="GET /runs/{id}")

    @task(2)
    def days(self) -> None:
        self.client.get(f"/api/v1/runs/{STORED['id']}/days", name="GET /runs/{id}/days")

    @task(2)
    def trace(self) -> None:
        self.client.get(
            f"/api/v1/runs/{STORED['id']}/days/1/vehicles/0/trace?max_points=500",
            name="GET trace (500 points)",
        )

    @task(1)
    def health(self) -> None:
        self.client.get("/healthz", name="GET /healthz")


class Launcher(HttpUser):
    fixed_count = 1
    wait_time = between(5, 10)

    @task
    def launch(self) -> None:
        r = self.client.post("/api/v1/runs", json=RUN, name="POST /runs")
        if r.status_code == 202:
            self.client.post(f"/api/v1/runs/{r.json()['id']}/cancel", name="POST cancel")


class Planner(HttpUser):
    fixed_count = 2
    wait_time = between(1, 2)

    @task
    def plan(self) -> None:
        self.client.post("/api/v1/plan", json=PLAN, name="POST /plan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--users", type=int, default=20, help="All users (3 are not readers).")
    ap.add_argument("--no-write", action="store_true")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        proc, url = start_server(Path(tmp), run_workers=2)
        try:
            with httpx.Client(base_url=f"{url}/api/v1", timeout=60) as c:
                STORED["id"] = rid = c.post("/runs", json=RUN).json()["id"]
                while c.get(f"/runs/{rid}").json()["status"] in ("queued", "running"):
                    time.sleep(0.5)
                busy = [c.post("/runs", json=BUSY | {"seed": s}).json()["id"] for s in (1, 2)]
            env = Environment(user_classes=[Reader, Launcher, Planner], host=url)
            runner = env.create_local_runner()
            load0 = os.getloadavg()[0]
            runner.start(a.users, spawn_rate=10)
            gevent.spawn_later(a.seconds, runner.quit)
            runner.greenlet.join()
            with httpx.Client(base_url=f"{url}/api/v1", timeout=60) as c:
                still = [c.get(f"/runs/{r}").json() for r in busy]
        finally:
            proc.terminate()
            proc.wait(timeout=60)
    rows = []
    for (name, _method), s in sorted(env.stats.entries.items()):
        rows.append((f"{name}", s.num_requests, s.num_requests / a.seconds,
                     s.get_response_time_percentile(0.5), s.get_response_time_percentile(0.99),
                     s.num_failures))  # fmt: skip
    tot = env.stats.total
    reads = [p99 for n, _, _, _, p99, _ in rows if n.startswith("GET")]
    rows.append(("all", tot.num_requests, tot.num_requests / a.seconds,
                 tot.get_response_time_percentile(0.5), tot.get_response_time_percentile(0.99),
                 tot.num_failures))  # fmt: skip
    table = "\n".join(
        f"| {n} | {k} | {rps:.1f} | {p50:.0f} | {p99:.0f} | {f} |"
        for n, k, rps, p50, p99, f in rows
    )
    errors = "; ".join(f"{e.method} {e.name}: {e.error} ×{e.occurrences}"
                       for e in env.stats.errors.values()) or "none"  # fmt: skip
    running = ", ".join(f"run {r['id']} {r['status']}, {r['progress']['days_done']} days done"
                        for r in still)  # fmt: skip
    md = "\n\n".join(
        [
            "## Load (bench/bench_load.py)",
            machine_line(),
            f"locust {locust.__version__} headless, in-process, on loopback against real uvicorn "
            f"(`hierctl serve`, 1 server process, an embedded Dask cluster of 2 run workers, "
            f"SQLite): {a.users} users for {a.seconds:g} s ({a.users - 3} readers with 0.2-0.5 s "
            "think time, 1 launcher of a 2-day `small` run every 5-10 s, cancelled at once, 2 "
            "planners of an 8-customer, 2-vehicle POST /plan every 1-2 s), while two 100-day "
            f"`paper` runs execute (at the end: {running}). 1-min load average at the start "
            f"{load0:.1f} (the machine is shared). Latency in ms; a failure is any non-2xx "
            f"response or a connection error. Errors: {errors}.",
            "| request | requests | per s | p50 | p99 | failures |\n|---|---|---|---|---|---|\n"
            + table,
            f"Target (issue 18): 0 errors and a read p99 under 500 ms while two runs execute. "
            f"Here: {tot.num_failures} failures; read p99 {min(reads):.0f}-{max(reads):.0f} ms.",
        ]
    )
    print(md)
    if not a.no_write:
        write_section("load", md)


if __name__ == "__main__":
    main()
