"""Idempotency-Key on POST /runs and POST /studies (app/idempotency.py), in-process on each
backend: a retry with the key answers the first request's resource and creates nothing."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import httpx

from tests.app.conftest import InProcess
from tests.worlds import TINY_RUN

RUN = {**TINY_RUN, "days": 1}
STUDY = {"preset": "small", "seeds": "0", "p_e": [0.5], "replan": ["never"], "days": 1}


def _total(c: httpx.Client) -> int:
    return c.get("/runs", params={"limit": 1}).json()["total"]


def test_a_retry_with_the_key_returns_the_same_run(app_server: InProcess) -> None:
    with app_server.client() as c:
        before = _total(c)
        first = c.post("/runs", json=RUN, headers={"Idempotency-Key": "retry-1"})
        again = c.post("/runs", json=RUN, headers={"Idempotency-Key": "retry-1"})
        assert first.status_code == again.status_code == 202, again.text
        assert again.json()["id"] == first.json()["id"]
        assert again.headers["location"] == first.headers["location"]
        assert _total(c) == before + 1
        # no key, or another key: a new run each time, as before
        other = c.post("/runs", json=RUN, headers={"Idempotency-Key": "retry-2"})
        plain = c.post("/runs", json=RUN)
        assert len({first.json()["id"], other.json()["id"], plain.json()["id"]}) == 3
        assert _total(c) == before + 3


def test_the_key_with_another_body_is_a_422_that_creates_nothing(
    app_server: InProcess,
) -> None:
    with app_server.client() as c:
        assert c.post("/runs", json=RUN, headers={"Idempotency-Key": "k-body"}).status_code == 202
        before = _total(c)
        r = c.post("/runs", json={**RUN, "seed": 2}, headers={"Idempotency-Key": "k-body"})
        assert r.status_code == 422
        assert r.json()["errors"][0]["field"] == "Idempotency-Key"
        assert "another" in r.json()["errors"][0]["reason"]
        assert _total(c) == before


def test_a_bad_key_is_a_422(app_server: InProcess) -> None:
    with app_server.client() as c:
        before = _total(c)
        for bad in ("x" * 256, "has space", ""):
            r = c.post("/runs", json=RUN, headers={"Idempotency-Key": bad})
            assert r.status_code == 422, (bad, r.text)
            assert r.json()["errors"][0]["field"] == "Idempotency-Key"
        assert _total(c) == before


def test_concurrent_requests_with_one_key_create_one_run(app_server: InProcess) -> None:
    with app_server.client() as c:
        before = _total(c)

        def post(_: int) -> httpx.Response:
            return c.post("/runs", json=RUN, headers={"Idempotency-Key": "race"})

        with ThreadPoolExecutor(8) as pool:
            answers = list(pool.map(post, range(8)))
        assert {r.status_code for r in answers} == {202}, [r.text for r in answers]
        assert len({r.json()["id"] for r in answers}) == 1
        assert _total(c) == before + 1


def test_a_deleted_run_frees_its_key(app_server: InProcess) -> None:
    with app_server.client() as c:
        first = c.post("/runs", json=RUN, headers={"Idempotency-Key": "gone"}).json()["id"]
        c.post(f"/runs/{first}/cancel")
        assert c.delete(f"/runs/{first}").status_code == 204
        again = c.post("/runs", json=RUN, headers={"Idempotency-Key": "gone"})
        assert again.status_code == 202 and again.json()["id"] != first


def test_a_study_retry_answers_as_the_first_request(app_server: InProcess) -> None:
    with app_server.client() as c:
        first = c.post("/studies", json=STUDY, headers={"Idempotency-Key": "study-1"})
        again = c.post("/studies", json=STUDY, headers={"Idempotency-Key": "study-1"})
        assert first.status_code == 202 and again.status_code == 202, again.text
        assert again.json()["id"] == first.json()["id"]
        # without the key the same spec is the stored study, answered 200 (as before)
        assert c.post("/studies", json=STUDY).status_code == 200
        r = c.post("/studies", json={**STUDY, "days": 2}, headers={"Idempotency-Key": "study-1"})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "Idempotency-Key"


def test_a_stored_run_is_a_202_even_if_its_submission_cannot_reach_the_database(
    app_server: InProcess,
) -> None:
    """Once the run is committed the answer is a 202 whatever follows: the supervisor's
    quick submission finding no free connection (a burst) leaves it to the next tick."""
    from sqlalchemy.exc import TimeoutError as PoolTimeout

    supervisor = app_server._client.app.state.supervisor  # type: ignore[attr-defined]
    real = supervisor.submit_queued

    def exhausted(run_id: int) -> None:
        raise PoolTimeout("QueuePool limit of size 10 overflow 10 reached")

    supervisor.submit_queued = exhausted
    try:
        with app_server.client() as c:
            before = _total(c)
            r = c.post("/runs", json=RUN)
            assert r.status_code == 202, r.text
            assert _total(c) == before + 1
            run = c.get(f"/runs/{r.json()['id']}").json()
    finally:
        supervisor.submit_queued = real
    assert run["status"] in ("queued", "running", "succeeded")
