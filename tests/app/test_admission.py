"""The write line (app/admission.py) on a small ASGI app: at most N writes at once, the rest
wait up to the deadline, then a 503 with Retry-After; reads and /plan never wait."""

from __future__ import annotations

import asyncio

import httpx
import pytest
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import JSONResponse
from starlette.routing import Route

from app.admission import WriteAdmission, WriteLine


def _app(line: WriteLine, release: asyncio.Event, inside: list[int]) -> WriteAdmission:
    async def slow(request: Request) -> JSONResponse:
        inside.append(1)
        await release.wait()
        return JSONResponse({"ok": True}, status_code=202)

    async def read(request: Request) -> JSONResponse:
        return JSONResponse({"active": line.active, "waiting": line.waiting})

    routes = [
        Route("/api/v1/runs", slow, methods=["POST"]),
        Route("/api/v1/runs", read, methods=["GET"]),
        Route("/api/v1/plan", slow, methods=["POST"]),
    ]
    return WriteAdmission(Starlette(routes=routes), line)


async def _client(app: WriteAdmission) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://t")


@pytest.mark.anyio
async def test_writes_beyond_the_line_wait_then_get_503() -> None:
    line = WriteLine(concurrency=2, wait_s=0.3, retry_after_s=7)
    release, inside = asyncio.Event(), []
    async with await _client(_app(line, release, inside)) as c:
        writes = [asyncio.create_task(c.post("/api/v1/runs")) for _ in range(5)]
        await asyncio.sleep(0.1)
        assert len(inside) == 2 and line.active == 2 and line.waiting == 3
        read = await c.get("/api/v1/runs")  # a read does not queue behind the writes
        assert read.status_code == 200 and read.json() == {"active": 2, "waiting": 3}
        await asyncio.sleep(0.4)  # past the deadline: the three waiting ones were refused
        release.set()
        answers = [await w for w in writes]
    codes = sorted(r.status_code for r in answers)
    assert codes == [202, 202, 503, 503, 503]
    busy = next(r for r in answers if r.status_code == 503)
    assert busy.headers["retry-after"] == "7"
    assert busy.json()["errors"][0]["field"] is None
    assert "nothing was changed" in busy.json()["detail"]
    assert len(inside) == 2  # a refused write never reached its handler
    assert (line.active, line.waiting, line.rejected) == (0, 0, 3)


@pytest.mark.anyio
async def test_a_waiting_write_gets_the_slot_a_finished_one_frees() -> None:
    line = WriteLine(concurrency=1, wait_s=5.0)
    release, inside = asyncio.Event(), []
    async with await _client(_app(line, release, inside)) as c:
        first = asyncio.create_task(c.post("/api/v1/runs"))
        second = asyncio.create_task(c.post("/api/v1/runs"))
        await asyncio.sleep(0.1)
        assert line.waiting == 1
        release.set()
        assert (await first).status_code == 202 and (await second).status_code == 202
    assert len(inside) == 2 and line.rejected == 0


@pytest.mark.anyio
async def test_no_wait_refuses_at_once_and_plan_is_not_a_write() -> None:
    line = WriteLine(concurrency=1, wait_s=0)
    release, inside = asyncio.Event(), []
    async with await _client(_app(line, release, inside)) as c:
        first = asyncio.create_task(c.post("/api/v1/runs"))
        await asyncio.sleep(0.05)
        assert (await c.post("/api/v1/runs")).status_code == 503
        plan = asyncio.create_task(c.post("/api/v1/plan"))  # its own limit, not the line
        await asyncio.sleep(0.05)
        assert len(inside) == 2
        release.set()
        assert (await first).status_code == 202 and (await plan).status_code == 202


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"
