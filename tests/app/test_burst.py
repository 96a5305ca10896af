"""A burst of writes against a real server (issue 34): 300 concurrent POST /runs and 20
readers. No request is a 500; every 202 is a stored run and every 503 (the write line full
past its deadline, app/admission.py) stored nothing and says when to retry."""

from __future__ import annotations

import asyncio
import time

import httpx

from tests.app.conftest import Server
from tests.worlds import TINY_RUN

# a short line, so that the burst overflows it on any machine; one run worker (the runs the
# burst creates execute meanwhile: the test is about the API, not them)
SERVER_ENV = {
    "HIERCTL_WRITE_CONCURRENCY": "2",
    "HIERCTL_WRITE_WAIT_S": "1",
    "HIERCTL_RUN_WORKERS": "1",
}
WRITES, READERS = 300, 20


async def _burst(base: str) -> tuple[list[tuple[int, httpx.Response]], list[float]]:
    limits = httpx.Limits(max_connections=WRITES + READERS, max_keepalive_connections=0)
    async with httpx.AsyncClient(base_url=base, timeout=120.0, limits=limits) as c:
        stop = asyncio.Event()
        reads: list[float] = []

        async def reader() -> None:
            while not stop.is_set():
                t0 = time.monotonic()
                r = await c.get("/runs", params={"limit": 5})
                assert r.status_code == 200, r.text
                reads.append(time.monotonic() - t0)

        async def write(seed: int) -> tuple[int, httpx.Response]:
            return seed, await c.post("/runs", json={**TINY_RUN, "days": 1, "seed": seed})

        readers = [asyncio.create_task(reader()) for _ in range(READERS)]
        answers = await asyncio.gather(*(write(1000 + i) for i in range(WRITES)))
        stop.set()
        await asyncio.gather(*readers)
    return answers, reads


def test_a_burst_of_creations_is_never_a_500_and_loses_nothing(server: Server) -> None:
    answers, reads = asyncio.run(_burst(f"{server.url}/api/v1"))
    codes = [r.status_code for _, r in answers]
    assert set(codes) <= {202, 503}, sorted(set(codes))
    accepted = {seed for seed, r in answers if r.status_code == 202}
    refused = {seed for seed, r in answers if r.status_code == 503}
    assert accepted and refused  # the line held some and turned some away
    for _, r in answers:
        if r.status_code == 503:
            assert r.headers["retry-after"].isdigit()
            assert "nothing was changed" in r.json()["detail"]
    stored = {s for (s,) in server.query("SELECT seed FROM runs WHERE seed >= 1000")}
    assert stored == accepted  # every 202 a run, no run behind a 503
    assert len(reads) >= READERS and max(reads) < 30.0
