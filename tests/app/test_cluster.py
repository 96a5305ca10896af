"""A real Dask cluster on loopback: `dask scheduler`, two `dask worker` processes and
`hierctl serve --scheduler`, on a real PostgreSQL (and SQLite) database.

Nothing is mocked: workers are killed with SIGKILL, the API server and the scheduler are
stopped and started again, and what the runs stored is compared with an uninterrupted run of
the same seed.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.app.conftest import ROOT, Server, finished, free_port, wait_for
from tests.db_backends import BACKENDS, fresh_database

DASK = str(Path(sys.executable).with_name("dask"))
LEASE = {"HIERCTL_LEASE_S": "3"}  # a lost worker's run resumes 3 s after its last renewal
RUN = {"preset": "small", "seed": 3}
# Faults on purpose (app/execution/faults.py), given to the workers: run 1 of seed 3 loses its
# worker after day 3; a run of seed 11 pauses after day 1 until the file `go` exists
PAUSED = 11
FAULTS = f"crash@day=3@seed=3@run=1,pause@day=1@seed={PAUSED}@until={{dir}}/go"


class DaskCluster:
    """A scheduler and its workers as subprocesses (each worker: a nanny, one process, one
    thread), the workers pointed at the test's database."""

    def __init__(self, log_dir: Path, database_url: str) -> None:
        self.log_dir, self.database_url = log_dir, database_url
        self.port = free_port()
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.kept: list[_Kept] = []

    @property
    def address(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _spawn(self, name: str, args: list[str]) -> subprocess.Popen:
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIERCTL_")}
        env["HIERCTL_DATABASE_URL"] = self.database_url
        env["HIERCTL_TEST_FAULT"] = FAULTS.format(dir=self.log_dir)
        log = open(self.log_dir / f"{name}.log", "a")  # noqa: SIM115
        return subprocess.Popen([DASK, *args], cwd=ROOT, env=env, stdout=log, stderr=log)

    def start_scheduler(self) -> None:
        self.scheduler = self._spawn(
            "scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                          "--no-dashboard"],
        )  # fmt: skip

    def start_worker(self, kept: bool = False) -> None:
        """A worker; ``kept``: as docs/service.md tells an operator, with no death timeout
        (started while the scheduler is away, it waits for it) under a restart policy (it
        closes with its scheduler and is started again), as compose's `restart:` does."""
        args = ["worker", self.address, "--nthreads", "1", "--nworkers", "1", "--host",
                "127.0.0.1", "--no-dashboard"]  # fmt: skip
        if kept:
            name = f"kept{len(self.kept)}"
            self.kept.append(_Kept(lambda: self._spawn(name, args)))
            return
        self.workers.append(self._spawn(f"worker{len(self.workers)}", [*args, "--death-timeout",
                                                                         "60"]))  # fmt: skip

    def wait_for_workers(self, n: int, timeout: float = 60.0) -> None:
        from distributed import Client

        with Client(self.address, timeout=timeout) as c:
            c.wait_for_workers(n, timeout=timeout)

    def stop(self) -> None:
        for k in self.kept:
            k.stopping.set()
            k.join()
        self.kept = []
        for p in [*self.workers, self.scheduler]:
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
        self.workers, self.scheduler = [], None


class _Kept(threading.Thread):
    """A worker process started again whenever it exits (a restart policy), until stopped;
    ``starts`` counts its starts."""

    def __init__(self, spawn) -> None:
        super().__init__(daemon=True)
        self.spawn, self.stopping, self.starts = spawn, threading.Event(), 0
        self.start()

    def run(self) -> None:
        while not self.stopping.is_set():
            proc = self.spawn()
            self.starts += 1
            while proc.poll() is None and not self.stopping.wait(0.2):
                pass
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            self.stopping.wait(1.0)  # compose's restart back-off starts at ~0.1 s


@pytest.fixture(params=BACKENDS)
def cluster(request, tmp_path) -> Iterator[tuple[DaskCluster, Server]]:
    with fresh_database(request.param, tmp_path) as url:
        dask = DaskCluster(tmp_path, url)
        srv = Server(tmp_path, database_url=url, extra_args=["--scheduler", dask.address],
                     env=LEASE)  # fmt: skip
        try:
            dask.start_scheduler()
            dask.start_worker()
            dask.start_worker()
            dask.wait_for_workers(2)
            srv.start()
            yield dask, srv
        finally:
            srv.stop()
            dask.stop()


def _driven(c: httpx.Client, run_id: int) -> list[tuple[list[int], list[list[int]], list]]:
    """Per day: customers served per vehicle, the nodes each vehicle visited, its SOCs."""
    out = []
    for d in c.get(f"/runs/{run_id}/days").json():
        vehicles = c.get(f"/runs/{run_id}/days/{d['day']}/plans").json()["vehicles"]
        out.append((
            [v["customers_served"] for v in d["vehicles"]],
            [[x["node"] for x in v["visits"]] for v in vehicles],
            [[x["soc"] for x in v["visits"]] for v in vehicles],
        ))  # fmt: skip
    return out


def test_a_worker_killed_mid_run_costs_only_its_day(cluster) -> None:
    """The worker executing a run dies (SIGKILL, app/execution/faults.py) after day 3: Dask runs the
    task again, which takes the run over once the dead worker's lease expires and goes on
    from the last stored day. What it stores equals an uninterrupted run of the same seed on
    the other worker."""
    _dask, srv = cluster
    with srv.client() as c:
        killed = c.post("/runs", json={**RUN, "days": 6}).json()["id"]
        straight = c.post("/runs", json={**RUN, "days": 6}).json()["id"]
        assert killed == 1  # the run the fault is for
        run = wait_for(c, killed, finished, timeout=240)
        assert run["status"] == "succeeded", run["error"]
        ((attempt,),) = srv.query("SELECT attempt FROM runs WHERE id = :i", i=killed)
        assert attempt == 2  # taken over once
        assert wait_for(c, straight, finished)["status"] == "succeeded"
        days = c.get(f"/runs/{killed}/days").json()
        assert [d["day"] for d in days] == list(range(1, 7))
        got, want = _driven(c, killed), _driven(c, straight)
        for day, (g, w) in enumerate(zip(got, want, strict=True), start=1):
            assert g[0] == w[0] and g[1] == w[1], f"day {day}"
            for gs, ws in zip(g[2], w[2], strict=True):  # Level 0 restored up to round-off
                np.testing.assert_allclose(gs, ws, atol=0.05, err_msg=f"day {day}")
        started = [e for e in _event_kinds(c, killed) if e == "run_started"]
        assert len(started) == 2


def _event_kinds(c: httpx.Client, run_id: int) -> list[str]:
    kinds = []
    with c.stream("GET", f"/runs/{run_id}/events") as r:
        for line in r.iter_lines():
            if line.startswith("event: "):
                kinds.append(line[7:])
    return kinds


def test_the_api_server_is_not_in_the_data_path(cluster) -> None:
    """SIGKILL the API server mid-run: the run goes on on the cluster; a server started
    later shows it finished with every day stored."""
    _dask, srv = cluster
    with srv.client() as c:
        run_id = c.post("/runs", json={**RUN, "days": 12}).json()["id"]
        wait_for(c, run_id, lambda r: r["progress"]["days_done"] >= 1)
    srv.stop(signal.SIGKILL)
    t0 = time.monotonic()
    while srv.query("SELECT status FROM runs WHERE id = :i", i=run_id)[0][0] == "running":
        assert time.monotonic() - t0 < 120, "the run stopped with the API server"
        time.sleep(0.2)
    srv.start()
    with srv.client() as c:
        run = c.get(f"/runs/{run_id}").json()
        assert run["status"] == "succeeded", run["error"]
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == list(range(1, 13))


def test_a_run_whose_scheduler_stops_is_interrupted_and_resumes(cluster) -> None:
    """With automatic resumes off (HIERCTL_AUTO_RESUMES=0), the interrupted run waits for
    POST .../resume (the automatic way: test_a_scheduler_restart_heals_...)."""
    dask, srv = cluster
    srv.stop()
    srv.extra_env = {**srv.extra_env, "HIERCTL_AUTO_RESUMES": "0"}  # not LEASE itself
    srv.start()
    with srv.client() as c:
        # paused after day 1 (app/execution/faults.py): running when the scheduler stops
        run_id = c.post("/runs", json={**RUN, "seed": PAUSED, "days": 3}).json()["id"]
        wait_for(c, run_id, lambda r: r["progress"]["days_done"] >= 1)
        dask.scheduler.send_signal(signal.SIGTERM)
        dask.scheduler.wait(timeout=30)
        run = wait_for(c, run_id, finished, timeout=120)
        assert run["status"] == "interrupted", run
        assert run["progress"]["days_done"] == 1
        assert "resume" in run["error"]
        dask.stop()  # workers whose scheduler went away: started afresh with it
        dask.start_scheduler()
        dask.start_worker()
        dask.wait_for_workers(1)
        (dask.log_dir / "go").touch()  # the resumed run goes on past day 1
        assert c.post(f"/runs/{run_id}/resume").status_code == 202
        run = wait_for(c, run_id, finished, timeout=120)
        assert run["status"] == "succeeded", run["error"]
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [1, 2, 3]


def test_eight_runs_on_two_workers_with_twenty_readers(cluster) -> None:
    _dask, srv = cluster
    errors: list[str] = []
    stop = threading.Event()
    with srv.client() as c:
        ids = [c.post("/runs", json={**RUN, "seed": s, "days": 3}).json()["id"] for s in range(8)]

    def read(k: int) -> None:
        with srv.client() as rc:
            while not stop.is_set():
                run_id = ids[k % len(ids)]
                for path in (f"/runs/{run_id}", f"/runs/{run_id}/days", "/runs",
                             f"/runs/{run_id}/edges"):  # fmt: skip
                    try:
                        r = rc.get(path)
                        if r.status_code != 200:
                            errors.append(f"{path}: {r.status_code} {r.text[:200]}")
                    except httpx.HTTPError as e:
                        errors.append(f"{path}: {e!r}")

    readers = [threading.Thread(target=read, args=(k,)) for k in range(20)]
    for t in readers:
        t.start()
    try:
        with srv.client() as c:
            runs = [wait_for(c, i, finished, timeout=300) for i in ids]
    finally:
        stop.set()
        for t in readers:
            t.join()
    assert [r["status"] for r in runs] == ["succeeded"] * 8, [r["error"] for r in runs]
    assert errors == []
    workers = {row[0] for row in srv.query("SELECT worker FROM runs")}
    assert len(workers) == 2, "both workers executed runs"


@pytest.mark.parametrize("cluster", ["sqlite"], indirect=True)
def test_a_day_past_the_timeout_fails_the_run_and_restarts_its_worker(cluster) -> None:
    """A day held past HIERCTL_DAY_TIMEOUT_S (by the test's pause after day 1, which counts
    to day 2): the supervisor fails the run (resumable) and restarts the worker through its
    nanny; the cluster then runs the next. (A paper day's own length, ~1 s now, is no sure
    overrun of 0.5 s: the supervisor looks every 2 s, and it saw none of them in a CI run.)"""
    dask, srv = cluster
    srv.stop()
    srv.extra_env["HIERCTL_DAY_TIMEOUT_S"] = "0.5"
    srv.start()
    with srv.client() as c:
        run_id = c.post("/runs", json={**RUN, "seed": PAUSED, "days": 3}).json()["id"]
        wait_for(c, run_id, lambda r: r["status"] == "running", timeout=60)
        ((pid,),) = srv.query("SELECT worker_pid FROM runs WHERE id = :i", i=run_id)
        run = wait_for(c, run_id, finished, timeout=60)
    assert run["status"] == "failed", run
    # day 2 (held by the pause), or day 1 itself on a loaded machine (a small day took over
    # 0.5 s at a load of 8-11 on 2 cores): either way the day past the timeout fails the run
    assert re.search(r"day [12] did not finish within 0\.5 s", run["error"]), run["error"]
    assert "resume" in run["error"]
    t0 = time.monotonic()
    while Path(f"/proc/{pid}").exists() and Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z":
        assert time.monotonic() - t0 < 60, "the worker was not restarted"
        time.sleep(0.2)
    dask.wait_for_workers(2)  # its nanny started a new one
    srv.stop()
    del srv.extra_env["HIERCTL_DAY_TIMEOUT_S"]
    srv.start()
    with srv.client() as c:
        nxt = c.post("/runs", json={**RUN, "days": 1}).json()["id"]
        assert wait_for(c, nxt, finished, timeout=120)["status"] == "succeeded"


def _faults_of_big_allocations() -> int:
    """Minor page faults of 200 allocations of 1 MiB, each written and freed (in a worker)."""
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(200):
        block = bytearray(1 << 20)  # malloc, zero-filled: every page written
        del block
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_run_workers_reuse_freed_memory_instead_of_mapping_it_again() -> None:
    """Dask's nanny freezes glibc's mmap threshold at 128 KiB (MALLOC_TRIM_THRESHOLD_), so a
    worker maps and unmaps every larger block again; connect() raises it on every worker."""
    from distributed import Client

    from app.execution.cluster import MMAP_THRESHOLD, connect, embedded_cluster

    assert MMAP_THRESHOLD > 1 << 20
    with embedded_cluster(1) as bare, Client(bare) as client:
        dask_default = client.submit(_faults_of_big_allocations, pure=False).result()
    with connect(None, workers=1) as client:
        ours = client.submit(_faults_of_big_allocations, pure=False).result()
    assert dask_default > 200 * 100  # ~256 fresh pages a block
    assert ours < 2_000  # the first block's pages, then the heap's own


@pytest.fixture
def healing_cluster(tmp_path) -> Iterator[tuple[DaskCluster, Server]]:
    """The cluster as docs/service.md and compose.yaml set it up to heal: two workers under
    a restart policy, on SQLite (the healing is the supervisor's, the same on PostgreSQL)."""
    with fresh_database("sqlite", tmp_path) as url:
        dask = DaskCluster(tmp_path, url)
        srv = Server(tmp_path, database_url=url, extra_args=["--scheduler", dask.address],
                     env=LEASE)  # fmt: skip
        try:
            dask.start_scheduler()
            dask.start_worker(kept=True)
            dask.start_worker(kept=True)
            dask.wait_for_workers(2)
            srv.start()
            yield dask, srv
        finally:
            srv.stop()
            dask.stop()


def test_a_scheduler_restart_heals_with_no_manual_step(healing_cluster) -> None:
    """The scheduler crashes (SIGKILL) while a run executes: the run's task records the
    scheduler's loss, the workers close and their restart policy starts them again, the
    server reconnects, and its supervisor resumes the run once the scheduler is back. The
    run succeeds, and what it stored equals a fault-free run of the same config."""
    dask, srv = healing_cluster
    assert dask.scheduler is not None
    with srv.client() as c:
        # paused after day 1 (app/execution/faults.py): running when the scheduler dies
        run_id = c.post("/runs", json={**RUN, "seed": PAUSED, "days": 3}).json()["id"]
        wait_for(c, run_id, lambda r: r["progress"]["days_done"] >= 1, timeout=120)
        dask.scheduler.kill()
        dask.scheduler.wait()
        run = wait_for(c, run_id, lambda r: r["status"] != "running", timeout=60)
        assert run["status"] == "interrupted" and run["progress"]["days_done"] == 1, run
        (dask.log_dir / "go").touch()  # the resumed run goes on past day 1
        dask.start_scheduler()
        back = time.time()
        ended = ("succeeded", "failed", "cancelled")  # not `interrupted`: it is now
        run = wait_for(c, run_id, lambda r: r["status"] in ended, timeout=120)
        assert run["status"] == "succeeded", run["error"]
        ((started,),) = srv.query("SELECT started_at FROM runs WHERE id = :i", i=run_id)
        heal_s = _timestamp(started) - back
        print(f"\ntime to heal: {heal_s:.1f} s from the scheduler's restart to the run "
              "claimed again")  # fmt: skip
        events = [(k, json.loads(d) if isinstance(d, str) else d) for k, d in srv.query(
            "SELECT kind, data FROM events WHERE run_id = :i AND kind IN ('queued', "
            "'run_finished') ORDER BY id", i=run_id)]  # fmt: skip
        assert [(k, d["status"], d.get("action"), d.get("cause")) for k, d in events] == [
            ("queued", "queued", None, None),
            ("run_finished", "interrupted", "interrupt", "scheduler_lost"),
            ("queued", "queued", "auto_resume", "scheduler_lost"),
            ("run_finished", "succeeded", "succeed", None),
        ]
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [1, 2, 3]
        assert all(k.starts >= 2 for k in dask.kept), "both workers were started again"
        straight = c.post("/runs", json={**RUN, "seed": PAUSED, "days": 3}).json()["id"]
        assert wait_for(c, straight, finished, timeout=120)["status"] == "succeeded"
        got, want = _driven(c, run_id), _driven(c, straight)
        for day, (g, w) in enumerate(zip(got, want, strict=True), start=1):
            assert g[0] == w[0] and g[1] == w[1], f"day {day}"
            for gs, ws in zip(g[2], w[2], strict=True):  # Level 0 restored up to round-off
                np.testing.assert_allclose(gs, ws, atol=0.05, err_msg=f"day {day}")


def _timestamp(value: object) -> float:
    """A stored UTC timestamp (SQLite's text, or a datetime) as seconds since the epoch."""
    from datetime import UTC, datetime

    when = value if isinstance(value, datetime) else datetime.fromisoformat(str(value))
    return (when if when.tzinfo else when.replace(tzinfo=UTC)).timestamp()
