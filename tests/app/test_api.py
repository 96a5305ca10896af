"""End-to-end API tests against a real uvicorn process, on SQLite and on PostgreSQL (the
contract tests run in-process: tests/app/test_api_contract.py).

The runs are real engine runs (CasADi Level 0, exact Level 1 router) on a small world; what
the API serves is checked against the engine's own results for the same seed, computed here.
"""

from __future__ import annotations

import json
import signal
import threading

import httpx
import numpy as np
import pytest

from sim.engine import Engine
from sim.presets import preset
from tests.app.conftest import Server, finished, finished_run, wait_for
from tests.worlds import TINY_RUN, TINY_WORLD

SMALL = {**TINY_RUN, "days": 3}
# The engine is deterministic for a seed even across runs in one process (Level 0 resets its
# QP memory at every departure), so the service's numbers equal the engine's up to what
# the storage round-trip may round.
TOL = 1e-9
LEASE = {"HIERCTL_LEASE_S": "3"}  # a lost worker's run resumes 3 s after its last renewal
# Runs of these seeds meet a fault on purpose (app/execution/faults.py): the worker running seed 902
# dies after day 2, that of seed 903 after its start (a continuation's: after day 1); a run
# of seed 904 pauses after day 1 until it is cancelled, so it is certainly still running
CRASH_AFTER_DAY_2, CRASH_AT_START, PAUSED = 902, 903, 904
FAULTS = f"crash@day=2@seed={CRASH_AFTER_DAY_2},crash@day=1@seed={CRASH_AT_START},"
FAULTS += f"pause@day=1@seed={PAUSED}"
SERVER_ENV = {"HIERCTL_TEST_FAULT": FAULTS}


@pytest.fixture(scope="module")
def reference():
    """The engine's own 4-day run of the same config and seed (day 4: the continuation)."""
    cfg = preset("small").with_overrides(seed=1, days=4, world=TINY_WORLD)
    engine = Engine(cfg)
    days = [engine.run_day(d) for d in range(1, 5)]
    return engine, days


@pytest.fixture(scope="module")
def first_run(server):
    return finished_run(server, SMALL)


def _events(
    client, run_id: int, headers_last_event_id: int | None = None, **params
) -> list[tuple[str, dict]]:
    out = []
    headers = {} if headers_last_event_id is None else {"Last-Event-ID": str(headers_last_event_id)}
    with client.stream("GET", f"/runs/{run_id}/events", params=params, headers=headers) as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        kind = None
        for line in r.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: "):
                out.append((kind, json.loads(line[6:])))
    return out


def test_progress_is_followed_while_running(server) -> None:
    with server.client() as c:
        run_id = c.post("/runs", json=SMALL).json()["id"]
        seen = []
        while True:
            run = c.get(f"/runs/{run_id}").json()
            seen.append((run["status"], run["progress"]["days_done"]))
            if finished(run):
                break
        assert run["status"] == "succeeded"
        assert run["progress"] == {
            "days_done": 3,
            "days_total": 3,
            "first_day": 1,
            "last_day": 3,
            "last_day_done": 3,
            "fraction": 1.0,
        }
        assert ("running", 0) in seen or ("queued", 0) in seen
        done = [d for _, d in seen]
        assert done == sorted(done), "progress never goes back"
        assert run["started_at"] and run["finished_at"] and run["error"] is None
        ev = _events(c, run_id)  # the run has ended: the stream sends everything and ends
    kinds = [k for k, _ in ev]
    assert kinds[0] == "queued" and kinds[1] == "run_started" and kinds[-1] == "run_finished"
    assert kinds.count("day_finished") == 3
    assert "arrival" in kinds
    assert ev[-1][1]["status"] == "succeeded"


def test_event_stream_follows_a_run_to_its_end(server) -> None:
    with server.client() as c:
        run_id = c.post("/runs", json={**SMALL, "days": 2}).json()["id"]
        ev = _events(c, run_id)  # opened while queued: returns when the run has finished
        run = c.get(f"/runs/{run_id}").json()
        assert run["status"] == "succeeded"
        assert [k for k, _ in ev].count("day_finished") == 2
        assert ev[-1][0] == "run_finished"
        ids = [d["id"] for _, d in ev]
        assert ids == sorted(ids) and len(set(ids)) == len(ids)
        # resuming after an event id sends only the later ones
        later = _events(c, run_id, after=ids[-3])
        assert [d["id"] for _, d in later] == ids[-2:]
        # joining with the last events only (a dashboard opening a long run)
        assert [d["id"] for _, d in _events(c, run_id, tail=2)] == ids[-2:]
        assert _events(c, run_id, tail=0) == []
        assert [d["id"] for _, d in _events(c, run_id, tail=1000)] == ids
        r = c.get(f"/runs/{run_id}/events", params={"tail": 1, "after": ids[0]})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "tail"
        assert c.get("/runs/424242/events", params={"tail": 1, "after": 1}).status_code == 404
        # a reconnecting EventSource keeps its URL (tail=1) and sends Last-Event-ID: it wins
        with c.stream(
            "GET",
            f"/runs/{run_id}/events",
            params={"tail": 1},
            headers={"Last-Event-ID": str(ids[-4])},
        ) as r:
            again = [int(x[4:]) for x in r.iter_lines() if x.startswith("id: ")]
        assert again == ids[-3:]
        # joining with `tail` first sends an id-only block (no event) at the join point
        with c.stream("GET", f"/runs/{run_id}/events", params={"tail": 0}) as r:
            assert r.read().decode() == f"id: {ids[-1]}\n\n"


def test_a_stream_joined_with_tail_resumes_at_the_join_point(server) -> None:
    """An EventSource reconnecting before it received any event sends the id of the join
    point (not nothing, which would apply `tail` again and skip the events in between)."""
    with server.client() as c:
        run_id = c.post("/runs", json={**SMALL, "days": 2}).json()["id"]
        with c.stream("GET", f"/runs/{run_id}/events", params={"tail": 0, "follow": False}) as r:
            first = r.read().decode().split("\n\n")[0]
        assert first.startswith("id: ") and "\n" not in first
        joined = int(first[4:])
        every = _events(c, run_id)  # follows the run to its end
        later = [d["id"] for _, d in every if d["id"] > joined]
        assert any(k == "day_finished" for k, _ in every) and later
        resumed = _events(c, run_id, tail=0, headers_last_event_id=joined)
        assert [d["id"] for _, d in resumed] == later


def test_two_runs_write_at_once(server) -> None:
    """Two workers commit their days to one SQLite file concurrently (WAL, busy timeout)."""
    with server.client() as c:
        ids = [c.post("/runs", json={**SMALL, "days": 2, "seed": s}).json()["id"] for s in (4, 5)]
        wait_for(c, ids[0], lambda r: r["status"] == "running")
        both = [wait_for(c, i, finished) for i in ids]
        assert [r["status"] for r in both] == ["succeeded", "succeeded"], [r["error"] for r in both]
        assert all(len(c.get(f"/runs/{i}/days").json()) == 2 for i in ids)


def test_concurrent_requests_on_a_new_world_share_it(server) -> None:
    """The first request on a world stores it; requests racing it find that row."""
    from concurrent.futures import ThreadPoolExecutor

    body = {**SMALL, "days": 1, "seed": 97}

    def post(_: int) -> httpx.Response:
        with server.client() as c:
            return c.post("/runs", json=body)

    with ThreadPoolExecutor(4) as pool:
        answers = list(pool.map(post, range(4)))
    assert [r.status_code for r in answers] == [202] * 4, [r.text for r in answers]
    assert len({r.json()["world_id"] for r in answers}) == 1
    with server.client() as c:
        for r in answers:
            c.post(f"/runs/{r.json()['id']}/cancel")


def test_days_plans_and_traces_agree_with_the_engine(server, first_run, reference) -> None:
    _, ref_days = reference
    run_id = first_run["id"]
    with server.client() as c:
        days = c.get(f"/runs/{run_id}/days").json()
        assert [d["day"] for d in days] == [1, 2, 3]
        for d, ref in zip(days, ref_days, strict=False):
            assert d["customers_served"] == ref.customers_served
            assert d["customers_planned"] == ref.customers_planned
            assert d["failures"] == ref.failures
            assert [v["customers_served"] for v in d["vehicles"]] == [
                v.customers_served for v in ref.vehicles
            ]
            assert d["min_soc_actual"] == pytest.approx(
                min(v.min_soc_actual for v in ref.vehicles), abs=TOL
            )
            plans = c.get(f"/runs/{run_id}/days/{d['day']}/plans").json()
            for pv, rv in zip(plans["vehicles"], ref.vehicles, strict=True):
                assert [[s["node"] for s in p["stops"]] for p in pv["plans"]] == [
                    p.nodes for p in rv.plans
                ]
                assert [p["cause"] for p in pv["plans"]] == [p.cause for p in rv.plans]
                np.testing.assert_allclose(
                    [s["soc_ref"] for s in pv["plans"][0]["stops"]], rv.plans[0].soc_ref, atol=TOL
                )
                assert [x["node"] for x in pv["visits"]] == [x.node for x in rv.visits]
        # the full trace of vehicle 0 on day 2, then a downsampled one and the CSV
        ref_tr = ref_days[1].vehicles[0].trace
        tr = c.get(f"/runs/{run_id}/days/2/vehicles/0/trace").json()
        assert tr["n_steps"] == len(ref_tr.t)
        np.testing.assert_allclose(tr["executed"]["soc"], ref_tr.soc, atol=TOL)
        np.testing.assert_allclose(tr["executed"]["z"], ref_tr.z, atol=TOL)
        assert tr["executed"]["edge_from"] == ref_tr.edge_from.tolist()
        assert len(tr["planned"]["pi0"]) == len(ref_days[1].vehicles[0].traversals)
        small = c.get(
            f"/runs/{run_id}/days/2/vehicles/0/trace", params={"fields": "soc", "max_points": 10}
        ).json()
        assert set(small["executed"]) == {"t", "soc"}
        assert len(small["executed"]["t"]) == 10  # at most max_points (was up to 11)
        assert small["every"] is None and tr["every"] == 1  # evenly spaced rows: no stride
        full_t = tr["executed"]["t"]
        assert small["executed"]["t"][0] == full_t[0] and small["executed"]["t"][-1] == full_t[-1]
        assert set(small["executed"]["t"]) <= set(full_t)
        csv = c.get(
            f"/runs/{run_id}/days/2/vehicles/0/trace", params={"fields": "v,soc", "format": "csv"}
        )
        assert csv.headers["content-type"].startswith("text/csv")
        lines = csv.text.strip().splitlines()
        assert lines[0] == "t,v,soc" and len(lines) == len(ref_tr.t) + 1
        assert float(lines[-1].split(",")[2]) == pytest.approx(ref_tr.soc[-1], abs=TOL)


def test_edges_and_bounds_agree_with_the_engine(server, first_run, reference) -> None:
    engine3 = Engine(preset("small").with_overrides(seed=1, days=3, world=TINY_WORLD))
    ref = engine3.run()
    run_id = first_run["id"]
    with server.client() as c:
        edges = c.get(f"/runs/{run_id}/edges").json()
        assert {(e["i"], e["j"]) for e in edges} == {(r.i, r.j) for r in ref.edges.values()}
        for rec in ref.edges.values():
            e = c.get(f"/runs/{run_id}/edges/{rec.j}/{rec.i}").json()  # either direction
            assert [(o["day"], o["vehicle"]) for o in e["observations"]] == sorted(
                (d, v) for d, v, _, _ in rec.observations
            )
            assert [b["day"] for b in e["bounds"]] == [b.day for b in rec.bounds]
            for got, want in zip(e["bounds"], rec.bounds, strict=True):
                assert got["count"] == want.count
                for k in ("time_lo", "time_hi", "energy_lo", "energy_hi"):
                    assert got[k] == pytest.approx(getattr(want, k), abs=TOL), k
        world = c.get(f"/runs/{run_id}/world").json()
        assert len(world["nodes"]) == 6 and world["nodes"][0]["kind"] == "depot"
        np.testing.assert_allclose(
            [[n["x"], n["y"]] for n in world["nodes"]], engine3.world.positions
        )
        assert len(world["edges"]) == 15
        e01 = world["edges"][0]
        assert e01["alpha_min"] < e01["alpha_max"]
        assert e01["v_max"] == pytest.approx(engine3.world.v_limit[0, 1])


def test_continue_from_starts_where_the_other_ended(server, first_run, reference) -> None:
    _, ref_days = reference
    a = first_run["id"]
    with server.client() as c:
        r = c.post("/runs", json={"continue_from": a, "days": 1})
        assert r.status_code == 202, r.text
        b = wait_for(c, r.json()["id"], finished)
        assert b["status"] == "succeeded", b["error"]
        assert b["continue_from"] == a
        assert (b["progress"]["first_day"], b["progress"]["last_day"]) == (4, 4)
        assert b["seed"] == 1 and b["config"]["world"]["n_customers"] == 4
        for edge in c.get(f"/runs/{a}/edges").json():
            i, j = edge["i"], edge["j"]
            ea = c.get(f"/runs/{a}/edges/{i}/{j}").json()
            eb = c.get(f"/runs/{b['id']}/edges/{i}/{j}").json()
            # B starts from A's end-of-run model (its day-3 row) ...
            assert eb["bounds"][0] == ea["bounds"][-1]
            # ... because it holds A's observations, marked inherited
            inherited = [o for o in eb["observations"] if o["inherited"]]
            assert len(inherited) == len(ea["observations"])
            assert {o["source_run_id"] for o in inherited} == {a}
        # the plan of B's first day is the one the engine makes on day 4 of a straight run
        plans = c.get(f"/runs/{b['id']}/days/4/plans").json()
        got = [v["plans"][0] for v in plans["vehicles"]]
        want = [v.plans[0] for v in ref_days[3].vehicles]
        assert [[s["node"] for s in p["stops"]] for p in got] == [p.nodes for p in want]
        for p, q in zip(got, want, strict=True):
            np.testing.assert_allclose([s["soc_ref"] for s in p["stops"]], q.soc_ref, atol=TOL)
        # Level 0 continues from A's traces too: day 4 is driven as in the straight run
        for got, want in zip(plans["vehicles"], ref_days[3].vehicles, strict=True):
            assert [x["node"] for x in got["visits"]] == [x.node for x in want.visits]
            np.testing.assert_allclose(
                [x["soc"] for x in got["visits"]], [x.soc for x in want.visits], atol=0.05
            )
        # another world cannot continue: 422 naming the field
        r = c.post("/runs", json={"continue_from": a, "seed": 2})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "continue_from"
        r = c.post("/runs", json={"continue_from": a, "preset": "paper"})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "preset"


def test_extend_a_finished_run(server) -> None:
    with server.client() as c:
        run_id = c.post("/runs", json={**SMALL, "days": 1}).json()["id"]
        wait_for(c, run_id, finished)
        r = c.post(f"/runs/{run_id}/extend", json={"days": 1})
        assert r.status_code == 202, r.text
        again = c.post(f"/runs/{run_id}/extend", json={"days": 1})
        assert again.status_code == 409, "a queued or running run cannot be extended"
        run = wait_for(c, run_id, finished)
        assert run["status"] == "succeeded"
        assert run["config"]["days"] == run["progress"]["days_total"] == 2
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [1, 2]
        ev = c.get(f"/runs/{run_id}/edges").json()
        assert all(e["latest"]["day"] == 2 for e in ev)


def _wait_rows(server, sql: str, run_id: int, timeout: float = 60.0) -> int:
    """Poll ``sql`` (counting something run ``run_id`` stored) until it is non-zero."""
    import time

    t0 = time.monotonic()
    while not (n := server.query(sql, id=run_id)[0][0]):
        assert time.monotonic() - t0 < timeout, f"never: {sql}"
        time.sleep(0.05)
    return n


def _compare_with_reference(c, run_id: int, ref_days) -> None:
    """Every stored day drives as the straight engine run did: Level 1 is restored exactly,
    Level 0 (α̂ exactly, safe sets up to the stored arrival speed) up to round-off."""
    days = c.get(f"/runs/{run_id}/days").json()
    for d in days:
        ref = ref_days[d["day"] - 1]
        assert [v["customers_served"] for v in d["vehicles"]] == [
            v.customers_served for v in ref.vehicles
        ]
        pv = c.get(f"/runs/{run_id}/days/{d['day']}/plans").json()["vehicles"]
        for got, want in zip(pv, ref.vehicles, strict=True):
            assert [s["node"] for s in got["plans"][0]["stops"]] == want.plans[0].nodes
            assert [x["node"] for x in got["visits"]] == [x.node for x in want.visits]
            np.testing.assert_allclose(
                [x["soc"] for x in got["visits"]], [x.soc for x in want.visits], atol=0.05
            )


def test_a_crashed_server_loses_only_the_day_in_progress(tmp_path, reference) -> None:
    """SIGKILL the server with its embedded cluster mid-run. Its workers stop at the end of
    their day (their scheduler is gone: interrupted) or die with it (the run's lease
    expires and the next server resumes it by itself); either way the days stored are
    kept, and the run completes as the straight run."""
    _, ref_days = reference
    srv = Server(tmp_path, env=LEASE).start()
    try:
        with srv.client() as c:
            run_id = c.post("/runs", json={**SMALL, "days": 4}).json()["id"]
            wait_for(c, run_id, lambda r: r["progress"]["days_done"] >= 1)
        srv.stop(signal.SIGKILL)  # a crash: no shutdown handler runs
        srv.start()
        with srv.client() as c:
            run = wait_for(c, run_id, finished, timeout=120)
            kept = run["progress"]["days_done"]
            assert 1 <= kept <= 4
            assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == list(
                range(1, kept + 1)
            )
            if run["status"] == "interrupted":
                assert "closed" in run["error"] and "resume" in run["error"]
                assert c.post(f"/runs/{run_id}/extend", json={"days": 0}).status_code == 422
                assert c.post(f"/runs/{run_id}/resume").status_code == 202, run
                run = wait_for(c, run_id, finished)
            assert run["status"] == "succeeded", run["error"]
            assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [1, 2, 3, 4]
            _compare_with_reference(c, run_id, ref_days)
            kinds = [k for k, _ in _events(c, run_id)]
            assert kinds.count("day_finished") == 4
    finally:
        srv.stop()


def test_a_dead_worker_costs_its_day_and_the_run_resumes_by_itself(server) -> None:
    """The worker executing a run dies (SIGKILL, app/execution/faults.py) after day 2: Dask runs its
    task again, which takes the run over once the dead worker's lease has expired, from the
    last stored day, and drives as the straight engine run does."""
    cfg = preset("small").with_overrides(seed=CRASH_AFTER_DAY_2, days=4, world=TINY_WORLD)
    engine = Engine(cfg)
    ref_days = [engine.run_day(d) for d in range(1, 5)]
    with server.client() as c:
        body = {**SMALL, "seed": CRASH_AFTER_DAY_2, "days": 4}
        run_id = c.post("/runs", json=body).json()["id"]
        run = wait_for(c, run_id, finished, timeout=120)
        assert run["status"] == "succeeded", run["error"]
        ((attempt,),) = server.query("SELECT attempt FROM runs WHERE id = :id", id=run_id)
        assert attempt == 2, "claimed, then taken over once"
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [1, 2, 3, 4]
        _compare_with_reference(c, run_id, ref_days)
        started = [d for k, d in _events(c, run_id) if k == "run_started"]
        assert [d["from_day"] for d in started] == [1, 3], "day 3 was not stored: run again"


def test_a_continuation_killed_before_its_first_day_resumes(server) -> None:
    """Its start (the bounds it inherits, stored as day first − 1) is written before its
    first day: the run taken over must rewrite it, not trip over the rows already there."""
    started_sql = "SELECT count(*) FROM events WHERE run_id = :id AND kind = 'run_started'"
    bounds_sql = "SELECT count(*) FROM edge_bounds WHERE run_id = :id AND day = 1"
    with server.client() as c:
        source = c.post("/runs", json={**SMALL, "seed": CRASH_AT_START, "days": 1}).json()["id"]
        assert wait_for(c, source, finished)["status"] == "succeeded"
        run_id = c.post("/runs", json={"continue_from": source, "days": 3}).json()["id"]
        # the start and its bounds are one transaction; the worker dies right after it
        _wait_rows(server, started_sql, run_id)
        ((kept,),) = server.query(bounds_sql, id=run_id)  # before the take-over (a lease later)
        assert kept > 0, "the inherited bounds were stored before day 2"
        run = wait_for(c, run_id, finished, timeout=120)
        assert run["status"] == "succeeded", run["error"]
        ((attempt,),) = server.query("SELECT attempt FROM runs WHERE id = :id", id=run_id)
        assert attempt == 2, "claimed, then taken over once"
        assert [d["day"] for d in c.get(f"/runs/{run_id}/days").json()] == [2, 3, 4]
        ((again,),) = server.query(bounds_sql, id=run_id)
        assert again == kept


def test_run_workers_get_the_configured_niceness(tmp_path) -> None:
    import os
    import sqlite3

    srv = Server(tmp_path, run_workers=1, env={"HIERCTL_RUN_WORKER_NICE": "3"}).start()
    try:
        with srv.client() as c:
            run_id = c.post("/runs", json={**SMALL, "days": 1}).json()["id"]
            wait_for(c, run_id, lambda r: r["status"] != "queued")
            with sqlite3.connect(tmp_path / "hierctl.db") as db:
                (pid,) = db.execute(
                    "SELECT worker_pid FROM runs WHERE id = ?", (run_id,)
                ).fetchone()
            server_nice = os.getpriority(os.PRIO_PROCESS, srv.proc.pid)
            assert os.getpriority(os.PRIO_PROCESS, pid) == min(server_nice + 3, 19)
            wait_for(c, run_id, finished)
    finally:
        srv.stop()


def test_a_locked_database_delays_runs_and_loses_nothing(tmp_path) -> None:
    """Another process holds SQLite's write lock past the busy timeout: the running run's
    next day cannot be written. Its task keeps the day in memory and writes it once the lock
    is free; the run goes on under the same claim and stores every day once. Meanwhile reads
    work (WAL) and a request that must write is a 503 that stores nothing."""
    import sqlite3
    import time

    db_path, go = tmp_path / "hierctl.db", tmp_path / "go"
    # the run pauses after day 1 until `go` exists (app/execution/faults.py): the lock is taken
    # first
    env = {"HIERCTL_SQLITE_BUSY_TIMEOUT_MS": "300",
           "HIERCTL_TEST_FAULT": f"pause@day=1@seed={PAUSED}@until={go}"}  # fmt: skip
    srv = Server(tmp_path, run_workers=1, env=env).start()
    try:
        with srv.client() as c:
            a = c.post("/runs", json={**SMALL, "seed": PAUSED, "days": 3}).json()["id"]
            wait_for(c, a, lambda r: r["progress"]["days_done"] >= 1)
            lock = sqlite3.connect(db_path, isolation_level=None)
            lock.execute("BEGIN IMMEDIATE")  # the write lock, as another writer would hold it
            go.touch()
            log_path = tmp_path / f"server-{srv.port}.log"
            try:
                t0 = time.monotonic()
                while f"run {a}: day 2" not in log_path.read_text():
                    assert time.monotonic() - t0 < 120, "the worker never hit the lock"
                    time.sleep(0.1)
                assert [d["day"] for d in c.get(f"/runs/{a}/days").json()] == [1]
                # a request that must write is refused with a retry hint, and stores nothing
                total = c.get("/runs").json()["total"]
                r = c.post("/runs", json={**SMALL, "days": 1})
                assert r.status_code == 503 and r.headers["retry-after"] == "5", r.text
                assert "database is locked" in r.json()["detail"]
                assert c.get("/runs").json()["total"] == total
            finally:
                lock.rollback()
                lock.close()
            run_a = wait_for(c, a, finished, timeout=120)
            assert run_a["status"] == "succeeded", run_a["error"]
            assert [d["day"] for d in c.get(f"/runs/{a}/days").json()] == [1, 2, 3]
            ((attempt,),) = srv.query("SELECT attempt FROM runs WHERE id = :id", id=a)
            assert attempt == 1, "the same claim throughout"
        assert "database unavailable" in log_path.read_text()
    finally:
        srv.stop()


def test_sigterm_to_the_whole_process_group_stops_the_server(tmp_path) -> None:
    """`kill -- -PGID` (or a service manager) signals the server and its embedded Dask workers
    at once. Busy or idle, the server must exit (uvicorn re-raises the signal once it has shut
    down) and the run it held ends interrupted, resumable, instead of hanging the shutdown."""
    import os

    srv = Server(tmp_path, run_workers=2, new_session=True, env=SERVER_ENV)
    try:
        for active in (True, False):
            srv.start()
            with srv.client() as c:
                if active:  # one worker busy (paused after day 1: still running), one idle
                    body = {**SMALL, "seed": PAUSED, "days": 3}
                    run_id = c.post("/runs", json=body).json()["id"]
                    wait_for(c, run_id, lambda r: r["progress"]["days_done"] >= 1)
                else:
                    assert c.get(f"/runs/{run_id}").json()["status"] == "interrupted"
            os.killpg(srv.proc.pid, signal.SIGTERM)
            # hung forever before; uvicorn re-raises the signal once it has shut down
            assert srv.proc.wait(timeout=30) in (0, -signal.SIGTERM)
            srv.proc = None
    finally:
        if srv.proc is not None:
            os.killpg(srv.proc.pid, signal.SIGKILL)
        srv.stop()


def test_an_idle_worker_killed_outright_does_not_hang_the_shutdown(tmp_path) -> None:
    """SIGKILL (the OOM killer) leaves a worker no way to unwind: with both embedded Dask
    workers killed outright (their nannies may be restarting them), SIGTERM still shuts the
    server down within a minute."""
    import os
    import subprocess

    srv = Server(tmp_path, run_workers=2).start()
    try:
        out = subprocess.run(
            ["pgrep", "-P", str(srv.proc.pid), "-f", "spawn_main"], capture_output=True, text=True
        ).stdout
        workers = [int(p) for p in out.split()]
        assert len(workers) == 2
        for pid in workers:
            os.kill(pid, signal.SIGKILL)
        srv.proc.send_signal(signal.SIGTERM)
        assert srv.proc.wait(timeout=60) in (0, -signal.SIGTERM)
        srv.proc = None
    finally:
        srv.stop()


def test_racing_deletes_and_cancels_are_409s_and_404s_never_500s(server) -> None:
    """Every transition is one compare-and-set: of four DELETEs racing on one stopped run
    one gives 204 and the others 404 (it is gone); DELETEs racing cancels on a running run
    give 409s (still active) or 202s, never a 500."""
    from concurrent.futures import ThreadPoolExecutor

    def race(calls) -> list[int]:
        gate = threading.Barrier(len(calls))

        def one(call) -> int:
            with server.client() as c:
                gate.wait()
                method, path = call
                return c.request(method, path).status_code

        with ThreadPoolExecutor(len(calls)) as pool:
            return list(pool.map(one, calls))

    with server.client() as c:
        # paused after day 1 until cancelled (app/execution/faults.py): running throughout the race
        run_id = c.post("/runs", json={**SMALL, "seed": PAUSED, "days": 3}).json()["id"]
        wait_for(c, run_id, lambda r: r["status"] == "running")
        path = f"/runs/{run_id}"
        mixed = race([("DELETE", path), ("POST", f"{path}/cancel")] * 2)
        assert all(code < 500 for code in mixed), mixed
        assert {mixed[0], mixed[2]} <= {409, 204, 404}  # the DELETEs
        assert 202 in mixed, mixed  # one cancel got through
        wait_for(c, run_id, finished)
        assert sorted(race([("DELETE", path)] * 4)) == [204, 404, 404, 404]
        assert c.get(path).status_code == 404


def test_cancel_and_delete(server) -> None:
    with server.client() as c:
        # paused after day 1 until cancelled (app/execution/faults.py): still running when it
        # arrives;
        # waited for at the pause itself (a cancel during day 1 may stop the run before it)
        run_id = c.post("/runs", json={**SMALL, "seed": PAUSED, "days": 3}).json()["id"]
        wait_for(c, run_id, lambda r: r["status"] == "running" and r["progress"]["days_done"] == 1)
        # a running run cannot be deleted (checked before the cancel: once cancel is asked the
        # run may stop between two requests, and a stopped run may be deleted)
        assert c.delete(f"/runs/{run_id}").status_code == 409
        r = c.post(f"/runs/{run_id}/cancel")
        assert r.status_code == 202 and r.json()["cancel_requested"]
        run = wait_for(c, run_id, finished)
        assert run["status"] == "cancelled"
        assert run["progress"]["days_done"] == 1
        assert c.post(f"/runs/{run_id}/cancel").status_code == 409
        assert c.get("/runs", params={"status": "cancelled"}).json()["total"] >= 1
        assert c.delete(f"/runs/{run_id}").status_code == 204
        assert c.get(f"/runs/{run_id}").status_code == 404
        assert c.get(f"/runs/{run_id}/days").status_code == 404
