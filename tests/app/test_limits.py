"""Bounded work and an honest contract (issue 18), against a real ``hierctl serve``.

One server with small limits: a 2 s wall-clock limit and one slot for POST /plan, a 64 KiB
body cap; each test asserts what the server does at a limit and that it still serves.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator

import httpx
import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.pool import NullPool

from app.errors import public_reason
from tests.app.conftest import Server
from tests.app.plan_bodies import plan_graph

LIMITS = {
    "HIERCTL_PLAN_CONCURRENCY": "1",
    "HIERCTL_PLAN_TIMEOUT_S": "2",
    "HIERCTL_PLAN_WORK_S": "1000",  # only the labels budget or the wall clock stop a plan
    "HIERCTL_PLAN_WORK_LABELS": "1000000000",
    "HIERCTL_MAX_BODY_BYTES": str(64 << 10),
}


HARD = plan_graph(16, fleet_size=1, time_limit=2000.0)  # ~150 s and ~800 MB unbounded (the issue)


@pytest.fixture(scope="module")
def srv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    s = Server(tmp_path_factory.mktemp("limits"), run_workers=1, env=LIMITS).start()
    try:
        yield s
    finally:
        s.stop()


def _planners(srv: Server) -> list[int]:
    """Pids of the server's planner processes (children of its forkserver)."""
    import psutil

    procs = psutil.Process(srv.proc.pid).children(recursive=True)
    server = {p.pid for p in procs if "forkserver" in " ".join(p.cmdline())}
    return [p.pid for p in procs if p.ppid() in server]


def _wait_no_planners(srv: Server, timeout: float = 5.0) -> None:
    t0 = time.monotonic()
    while _planners(srv):
        assert time.monotonic() - t0 < timeout, "a planner process outlived its request"
        time.sleep(0.05)


def test_a_plan_within_budget_is_optimal(srv) -> None:
    with srv.client() as c:
        r = c.post("/plan", json=plan_graph(5))
    assert r.status_code == 200, r.text
    assert r.json()["optimal"] is True and r.json()["bound"] is None


def test_the_router_budget_returns_the_best_plan_found(srv) -> None:
    # the same search, with the labels budget lowered in-process: the route is cut short
    from app.plan_compute import compute

    out = compute(HARD, {}, labels=20_000, seconds=1000)
    assert out["optimal"] is False and out["bound"] == "labels"
    assert out["plans"][0]["feasible"] and out["n_served"] >= 1
    full = compute(plan_graph(5), {}, labels=20_000, seconds=1000)
    assert full["optimal"] is True
    t0 = time.monotonic()
    timed = compute(HARD, {}, labels=10**9, seconds=0.3)
    assert timed["bound"] == "seconds" and timed["n_served"] >= 1
    assert time.monotonic() - t0 < 3


def test_a_plan_over_its_memory_limit_is_refused_without_touching_the_server() -> None:
    """The planner process's address space is capped: the plan fails there, not here."""
    import asyncio

    from app.plan_worker import PlanFailed, PlanPool
    from app.settings import Settings

    pool = PlanPool(Settings(plan_memory_mb=256, plan_work_labels=10**9, plan_work_s=1000))

    async def connected() -> bool:
        return False

    with pytest.raises(PlanFailed, match=r"256 MiB|out of memory"):
        asyncio.run(pool.run(HARD, {}, connected))
    assert not pool.running


def test_a_plan_past_its_wall_clock_limit_is_a_503_and_the_server_stays_responsive(srv) -> None:
    got: dict = {}

    def slow() -> None:
        with srv.client() as c:
            got["r"] = c.post("/plan", json=HARD)

    t = threading.Thread(target=slow)
    t0 = time.monotonic()
    t.start()
    time.sleep(0.5)
    h0 = time.monotonic()
    assert httpx.get(f"{srv.url}/healthz", timeout=5).status_code == 200
    assert time.monotonic() - h0 < 1.0  # the event loop is not computing the plan
    with srv.client() as c:  # the one slot is taken: 429 with Retry-After
        busy = c.post("/plan", json=plan_graph(3))
    assert busy.status_code == 429 and int(busy.headers["Retry-After"]) > 0
    assert busy.json()["errors"][0]["reason"]
    t.join()
    r = got["r"]
    assert r.status_code == 503 and "longer than" in r.json()["detail"], r.text
    assert int(r.headers["Retry-After"]) > 0
    assert time.monotonic() - t0 < 6
    _wait_no_planners(srv)


def test_a_client_that_goes_away_stops_its_plan(srv) -> None:
    t0 = time.monotonic()
    with pytest.raises(httpx.ReadTimeout), srv.client() as c:
        c.post("/plan", json=HARD, timeout=0.5)
    _wait_no_planners(srv, timeout=0.9)
    assert time.monotonic() - t0 < 1.8  # killed at the disconnect, not at the 2 s limit
    with srv.client() as c:
        assert c.post("/plan", json=plan_graph(3)).status_code == 200  # the slot is free


def test_bodies_over_the_limit_are_413_before_parsing(srv) -> None:
    big = b'{"x": "' + b"a" * (100 << 10) + b'"}'
    with srv.client() as c:
        r = c.post("/runs", content=big, headers={"content-type": "application/json"})
        assert r.status_code == 413, r.text
        assert r.json()["errors"][0]["field"] == "body"

        def chunks() -> Iterator[bytes]:  # no Content-Length: the bytes are counted
            yield big[: 50 << 10]
            yield big[50 << 10 :]

        r = c.post("/plan", content=chunks(), headers={"content-type": "application/json"})
        assert r.status_code == 413, r.text
        assert c.get("/runs").json()["total"] == 0  # nothing stored
    assert httpx.get(f"{srv.url}/healthz").status_code == 200


def test_a_stored_error_is_served_without_traceback_or_paths(srv) -> None:
    with srv.client() as c:
        run = c.post("/runs", json={"preset": "small", "days": 1}).json()
        c.post(f"/runs/{run['id']}/cancel")
        tb = (
            "MemoryError: Unable to allocate 29.6 GiB in /srv/hierctl/sim/engine.py\n"
            'Traceback (most recent call last):\n  File "/srv/hierctl/app/runner.py"'
        )
        engine = create_engine(srv.db_url, poolclass=NullPool)
        with engine.begin() as conn:
            conn.execute(
                text("UPDATE runs SET error = :e WHERE id = :i"), {"e": tb, "i": run["id"]}
            )
        engine.dispose()
        got = c.get(f"/runs/{run['id']}").json()["error"]
    assert got == "MemoryError: Unable to allocate 29.6 GiB in <path>"
    assert public_reason("its Dask worker tcp://127.0.0.1:1 closed; POST .../resume") == (
        "its Dask worker tcp://127.0.0.1:1 closed; POST .../resume"
    )


def test_an_unexpected_error_is_a_500_in_the_error_shape_without_its_traceback() -> None:
    """The app's own handler, in-process: a route that fails gets the documented body."""
    from starlette.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    app = create_app(Settings(startup_tasks=False))

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("secret at /srv/hierctl/app/x.py")

    r = TestClient(app, raise_server_exceptions=False).get("/boom")
    assert r.status_code == 500
    assert r.json()["errors"][0]["reason"].startswith("internal error")
    assert "/srv" not in r.text and "Traceback" not in r.text


def test_sigterm_stops_a_plan_in_progress(srv) -> None:
    """Last: it stops the module's server. Before, a plan held the shutdown until it ended."""
    got: dict = {}

    def slow() -> None:
        try:
            got["r"] = httpx.post(f"{srv.url}/api/v1/plan", json=HARD, timeout=30)
        except httpx.HTTPError as e:
            got["r"] = e

    t = threading.Thread(target=slow)
    t.start()
    t0 = time.monotonic()
    while not _planners(srv):
        assert time.monotonic() - t0 < 5
        time.sleep(0.05)
    import psutil

    planner = _planners(srv)[0]
    born = psutil.Process(planner).create_time()  # epoch seconds, as time.time()
    srv.proc.send_signal(signal.SIGTERM)

    def gone() -> bool:
        return not psutil.pid_exists(planner) or psutil.Process(planner).status() == "zombie"

    while not gone():
        assert time.time() - born < 10, "the planner outlived the server's SIGTERM"
        time.sleep(0.01)
    # killed by the shutdown, not ended by its own 2 s wall-clock limit (timed from the
    # planner's own start, so a slow spawn on a loaded machine does not count against it)
    assert time.time() - born < 1.9
    srv.proc.wait(timeout=15)
    t.join()
