"""Self-healing under chaos (issue 34): a study on a loopback Dask cluster whose workers are
killed and whose scheduler is restarted, against the same study without faults.

A `dask scheduler` and two `dask worker` processes under a restart policy (started again 1 s
after they exit, no ``--death-timeout``: docs/service.md, *Workers that heal*), the service
opened on them in this process (``app.bootstrap.open_service``: the supervisor, a 3 s lease)
on a fresh SQLite file. First RUNS `small` runs (seeds 0..RUNS-1, DAYS days) without faults;
then the same RUNS configs again while a worker process (the nanny's child: as the OOM killer
would) is SIGKILLed every KILL_EVERY s and the scheduler is SIGKILLed once, at RESTART_AT s,
and started again 3 s later. Nothing is resumed by hand. Reported: every chaos run's status,
whether each stored the same days as its fault-free twin (customers served per vehicle, the
nodes visited, the SOC at each visit within 0.05, as tests/app/test_cluster.py compares),
the take-overs and automatic resumes, and the time to heal: from the scheduler's restart to
the last run it interrupted claimed again.

Run: .venv/bin/python -m bench.bench_heal [--runs 40] [--days 3] [--no-write]
(writes section `heal` of docs/benchmarks.md)
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from sqlalchemy import select

from app.bootstrap import ServiceSettings, open_service
from app.db.models import EventRow, RunRow, VehicleDayRow
from app.runs import create_run
from app.schemas.runs import RunCreate
from app.settings import Settings
from bench._report import machine_line, write_section

DASK = str(Path(sys.executable).with_name("dask"))
ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Kept(threading.Thread):
    """A process started again 1 s after it exits (a restart policy), until stopped."""

    def __init__(self, spawn: Callable[[], subprocess.Popen[bytes]]) -> None:
        super().__init__(daemon=True)
        self.spawn, self.stopping = spawn, threading.Event()
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.start()

    def run(self) -> None:
        while not self.stopping.is_set():
            self.proc = self.spawn()
            self.starts += 1
            while self.proc.poll() is None and not self.stopping.wait(0.2):
                pass
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.stopping.wait(1.0)

    def stop(self) -> None:
        self.stopping.set()
        self.join()


class Cluster:
    def __init__(self, log_dir: Path) -> None:
        self.log_dir, self.port = log_dir, free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen[bytes] | None = None
        self.workers: list[Kept] = []

    def _spawn(self, name: str, args: list[str]) -> subprocess.Popen[bytes]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIERCTL_")}
        log = open(self.log_dir / f"{name}.log", "a")  # noqa: SIM115
        return subprocess.Popen([DASK, *args], cwd=ROOT, env=env, stdout=log, stderr=log)

    def start_scheduler(self) -> None:
        args = ["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"]
        self.scheduler = self._spawn("scheduler", args)

    def start_workers(self, n: int) -> None:
        args = ["worker", self.address, "--nthreads", "1", "--nworkers", "1", "--host",
                "127.0.0.1", "--no-dashboard"]  # fmt: skip
        for i in range(n):
            self.workers.append(Kept(lambda i=i: self._spawn(f"worker{i}", args)))

    def kill_a_worker(self, k: int) -> bool:
        """SIGKILL the worker process (the nanny's child) of kept worker ``k``: its nanny
        starts another."""
        kept = self.workers[k % len(self.workers)]
        try:
            children = psutil.Process(kept.proc.pid).children() if kept.proc else []
        except psutil.NoSuchProcess:
            return False
        for child in children:
            child.send_signal(signal.SIGKILL)
        return bool(children)

    def stop(self) -> None:
        for w in self.workers:
            w.stop()
        if self.scheduler is not None and self.scheduler.poll() is None:
            self.scheduler.kill()
            self.scheduler.wait()


def driven(s: Any, run_id: int) -> list[tuple[int, int, int, list[int], list[float]]]:
    rows = s.scalars(
        select(VehicleDayRow)
        .where(VehicleDayRow.run_id == run_id)
        .order_by(VehicleDayRow.day, VehicleDayRow.vehicle)
    )
    return [(r.day, r.vehicle, r.customers_served, [v["node"] for v in r.visits],
             [v["soc"] for v in r.visits]) for r in rows]  # fmt: skip


def same(a: list[Any], b: list[Any]) -> bool:
    if [x[:4] for x in a] != [x[:4] for x in b] or not a:
        return False
    return all(np.allclose(x[4], y[4], atol=0.05) for x, y in zip(a, b, strict=True))


def wait_all(factory: Any, ids: list[int], timeout: float) -> dict[int, str]:
    t0 = time.monotonic()
    while True:
        with factory() as s:
            rows = s.execute(select(RunRow.id, RunRow.status).where(RunRow.id.in_(ids)))
            status = {r.id: r.status for r in rows}
        if all(v in ("succeeded", "failed", "cancelled") for v in status.values()):
            return status
        if time.monotonic() - t0 > timeout:
            return status
        time.sleep(1.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--days", type=int, default=3)
    ap.add_argument("--kill-every", type=float, default=60.0)
    ap.add_argument("--restart-at", type=float, default=45.0)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-heal-") as tmp:
        tmpdir = Path(tmp)
        cluster = Cluster(tmpdir)
        url = f"sqlite:///{tmpdir / 'h.db'}"
        settings = Settings(database_url=url, scheduler=cluster.address, lease_s=3.0)
        try:
            cluster.start_scheduler()
            cluster.start_workers(2)
            with open_service(ServiceSettings(settings)) as service:
                factory = service.database.factory

                def study() -> list[int]:
                    with factory.begin() as s:
                        return [create_run(s, RunCreate(preset="small", seed=seed,
                                                        days=args.days), settings).id
                                for seed in range(args.runs)]  # fmt: skip

                t0 = time.monotonic()
                straight = study()
                base = wait_all(factory, straight, timeout=3600)
                base_s = time.monotonic() - t0
                print(f"fault-free: {args.runs} runs in {base_s:.0f} s", flush=True)

                t0 = time.monotonic()
                chaos = study()
                kills, restarted_at, k = 0, None, 0
                next_kill = t0 + args.kill_every
                while True:
                    now = time.monotonic()
                    if restarted_at is None and now - t0 >= args.restart_at:
                        assert cluster.scheduler is not None
                        cluster.scheduler.kill()
                        cluster.scheduler.wait()
                        time.sleep(3.0)
                        cluster.start_scheduler()
                        restarted_at = time.time()
                        print(f"scheduler restarted at {now - t0:.0f} s", flush=True)
                    if now >= next_kill:
                        kills += cluster.kill_a_worker(k)
                        k, next_kill = k + 1, now + args.kill_every
                        print(f"worker killed at {now - t0:.0f} s", flush=True)
                    status = wait_all(factory, chaos, timeout=0)
                    done = all(v in ("succeeded", "failed", "cancelled") for v in status.values())
                    if (done and restarted_at is not None) or now - t0 > 3600:
                        break
                    time.sleep(1.0)
                chaos_s = time.monotonic() - t0
                with factory() as s:
                    rows = {r.id: r for r in s.scalars(select(RunRow).where(RunRow.id.in_(chaos)))}
                    equal = sum(same(driven(s, a), driven(s, b))
                                for a, b in zip(straight, chaos, strict=True))  # fmt: skip
                    resumes = s.scalars(select(EventRow).where(
                        EventRow.run_id.in_(chaos), EventRow.kind == "queued")).all()  # fmt: skip
                    auto = [e for e in resumes if (e.data or {}).get("action") == "auto_resume"]
                    healed = [rows[e.run_id].started_at for e in auto]
                takeovers = sum(
                    1 for r in rows.values() if r.attempt and r.attempt > 1
                )  # claims beyond the first in the last queueing
                succeeded = sum(r.status == "succeeded" for r in rows.values())
                heal_s = (
                    max(h.timestamp() for h in healed if h) - restarted_at
                    if healed and restarted_at
                    else None
                )
        finally:
            cluster.stop()
    heal = "none interrupted" if heal_s is None else f"{heal_s:.1f} s"
    print(f"chaos: {succeeded}/{args.runs} succeeded, {equal}/{args.runs} equal to the "
          f"fault-free run, {kills} worker kills, 1 scheduler restart, {len(auto)} automatic "
          f"resumes, {takeovers} runs taken over in their last queueing; {chaos_s:.0f} s "
          f"(fault-free {base_s:.0f} s); time to heal {heal}")  # fmt: skip
    assert all(v == "succeeded" for v in base.values()), base
    md = f"""## A study that heals: worker kills and a scheduler restart (bench/bench_heal.py)

`bench/bench_heal.py`: {args.runs} `small` runs of {args.days} days on a loopback
cluster (a scheduler, two workers under a restart policy, no `--death-timeout`), SQLite, lease
3 s; once without faults, then the same configs with a worker process SIGKILLed every
{args.kill_every:g} s and the scheduler SIGKILLed at {args.restart_at:g} s and started
again 3 s later. Nothing resumed by hand. {machine_line()}

| figure | value |
|---|---|
| runs succeeded (chaos) | {succeeded} / {args.runs} |
| runs equal to their fault-free twin (served, visits, SOC within 0.05) | {equal} / {args.runs} |
| worker kills / scheduler restarts | {kills} / 1 |
| automatic resumes (`auto_resume` events) | {len(auto)} |
| runs taken over in their last queueing (attempt > 1) | {takeovers} |
| time to heal: scheduler restart → last run it interrupted claimed again | {heal} |
| wall time, chaos / fault-free | {chaos_s:.0f} s / {base_s:.0f} s |

Run: `.venv/bin/python -m bench.bench_heal --runs {args.runs} --days {args.days}`
"""
    if not args.no_write:
        write_section("heal", md)
    return 0 if succeeded == args.runs and equal == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
