"""Back-pressure for writes (ASGI middleware): at most ``concurrency`` writing requests at
once per server process, the rest wait in line up to ``wait_s``, then get a 503 with
``Retry-After`` before anything of them is read or stored.

Why: every request handler runs in a thread that holds a database connection until it ends.
A burst of writes (100 concurrent ``POST /runs``) took every connection of the pool and
every thread of the server; requests then waited the pool's 30 s and failed as 500s, reads
included, and the server answered nothing for minutes. With a line in front of the writes,
they take at most ``concurrency`` connections and threads, reads go on with the rest, and a
write that cannot be served in time is told so (503, nothing created) while the client can
still retry it, safely with an ``Idempotency-Key`` (app/idempotency.py).

Writes are POST, PUT, PATCH and DELETE under the API prefix, except those in ``exempt``
(``POST /plan`` stores nothing and has its own limit: app/plan_worker.py).
"""

from __future__ import annotations

import json

import anyio
from starlette.types import ASGIApp, Receive, Scope, Send

WRITE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


class WriteLine:
    """The line of one server process's writes: its slots and what the metrics read."""

    def __init__(self, concurrency: int, wait_s: float, retry_after_s: int = 5) -> None:
        self.concurrency, self.wait_s = concurrency, wait_s
        self.retry_after_s = max(1, retry_after_s)
        self._slots = anyio.Semaphore(concurrency)
        self.active = 0  # writes being handled now
        self.waiting = 0  # writes in line
        self.rejected = 0  # writes answered 503

    async def enter(self) -> bool:
        """A slot now, or within ``wait_s``; False if none came."""
        try:
            self._slots.acquire_nowait()
        except anyio.WouldBlock:
            if self.wait_s <= 0 or not await self._wait():
                self.rejected += 1
                return False
        self.active += 1
        return True

    async def _wait(self) -> bool:
        self.waiting += 1
        try:
            # a cancel scope: a timed-out wait never holds a slot (anyio guarantees it)
            with anyio.move_on_after(self.wait_s):
                await self._slots.acquire()
                return True
            return False
        finally:
            self.waiting -= 1

    def leave(self) -> None:
        self.active -= 1
        self._slots.release()

    def busy_reason(self) -> str:
        return (
            f"the server is busy with other writes ({self.concurrency} at once, "
            f"{self.waiting} waiting, none free within {self.wait_s:g} s); nothing was "
            f"changed: retry after {self.retry_after_s} s"
        )


class WriteAdmission:
    def __init__(
        self,
        app: ASGIApp,
        line: WriteLine,
        *,
        prefix: str = "/api/v1",
        exempt: frozenset[str] = frozenset({"/api/v1/plan"}),
    ) -> None:
        self.app, self.line = app, line
        self.prefix, self.exempt = prefix, exempt

    def is_write(self, scope: Scope) -> bool:
        path = scope.get("path", "")
        return (
            scope["type"] == "http"
            and scope.get("method") in WRITE_METHODS
            and path.startswith(self.prefix)
            and path not in self.exempt
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not self.is_write(scope):
            await self.app(scope, receive, send)
            return
        if not await self.line.enter():
            await self._reject(send)
            return
        try:
            await self.app(scope, receive, send)
        finally:
            self.line.leave()

    async def _reject(self, send: Send) -> None:
        reason = self.line.busy_reason()
        body = json.dumps({"detail": reason, "errors": [{"field": None, "reason": reason}]})
        await send(
            {
                "type": "http.response.start",
                "status": 503,
                "headers": [
                    (b"content-type", b"application/json"),
                    (b"retry-after", str(self.line.retry_after_s).encode()),
                ],
            }
        )
        await send({"type": "http.response.body", "body": body.encode()})
