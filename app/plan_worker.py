"""POST /plan in planner processes of their own: bounded in time, memory and number.

A forkserver (started once, with the planner imported) forks one process per plan, so a plan
costs no event-loop time and none of the server's memory: its address space is capped
(RLIMIT_AS), and a plan past its wall-clock limit, whose client went away, or still running
when the server stops, is killed. At most ``plan_concurrency`` run at once per server process.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import multiprocessing
import resource
import signal
import sys
import threading
import time
import warnings
from collections.abc import Awaitable, Callable
from multiprocessing.connection import Connection
from types import FrameType
from typing import Any

from starlette.concurrency import run_in_threadpool

from app.errors import ApiError, InvalidInput
from app.settings import Settings

log = logging.getLogger("hierctl.plan")
_CTX = multiprocessing.get_context("forkserver")
# A planner process re-runs the server's main module (multiprocessing does, see start()) with
# its imports preloaded: runpy's warning that such a module is already imported is moot there
warnings.filterwarnings(
    "ignore", r"'[\w.]+' found in sys\.modules after import", RuntimeWarning, "runpy"
)
# what _child passes to app.plan_compute.compute: body, level1, labels, seconds, since
ComputeArgs = tuple[dict[str, Any], dict[str, Any], int, float, float]
_Handler = Callable[[int, FrameType | None], Any]  # a Python-level signal handler
POLL_S = 0.02  # how often a waiting request looks at its planner and its client
RETRY_AFTER_S = 5


class Busy(ApiError):
    """Every planner slot is taken: retry after ``RETRY_AFTER_S``."""

    status = 429
    retry_after = RETRY_AFTER_S


class PlanFailed(ApiError):
    """The planner process hit a limit or stopped: a short reason, the rest in the log."""

    status = 503
    retry_after = RETRY_AFTER_S


def _child(conn: Connection, args: ComputeArgs, memory_bytes: int) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    # One plan, then the process ends: the cyclic collector, back on after each search
    # (planners.routing pauses it), would walk the millions of labels the search allocated
    # (they form no cycles; reference counting frees them), 0.35 s of CPU after an 8 s
    # search and so past the soft deadline, several times that under load
    gc.disable()
    from app.plan_compute import compute

    try:
        conn.send(("ok", compute(*args)))
    except InvalidInput as e:
        conn.send(("invalid", (e.message, e.field)))
    except MemoryError:
        conn.send(("memory", None))
    except Exception:
        log.exception("POST /plan failed")  # the traceback stays in the server's log
        conn.send(("error", None))


class PlanPool:
    """The planner processes of one server process."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.running: set[multiprocessing.process.BaseProcess] = set()
        self.stopping = False

    def start(self) -> None:
        """Start the forkserver now, not in the first plan's wall-clock time. It imports the
        planner and the server's main module: each child re-runs that module (multiprocessing
        does, for pickling), which costs ~1.5 s of imports (app.cli) unless they are there."""
        from multiprocessing import forkserver

        main = getattr(sys.modules["__main__"], "__spec__", None)
        names = ["__main__", "app.plan_worker", "app.plan_compute"]
        if main is not None and not main.name.endswith("__main__"):
            names.append(main.name)
        _CTX.set_forkserver_preload(names)
        forkserver.ensure_running()

    def stop_all(self) -> None:
        """Kill every planner (the server stops); their requests end with a 503."""
        self.stopping = True
        for p in list(self.running):
            if p.pid is not None:
                p.kill()

    def stop_on_signals(self) -> None:
        """On SIGTERM/SIGINT kill the planners first, then do what was installed (uvicorn's
        graceful shutdown, which would otherwise wait for each plan to end). Only from the
        main thread, where uvicorn runs (signals cannot be set from another, e.g. a
        TestClient's); elsewhere the lifespan's end stops them."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGTERM, signal.SIGINT):
            prev = signal.getsignal(sig)
            if not callable(prev):
                continue

            def handler(signum: int, frame: FrameType | None, prev: _Handler = prev) -> None:
                self.stop_all()
                prev(signum, frame)

            signal.signal(sig, handler)

    async def run(
        self,
        body: dict[str, Any],
        level1: dict[str, Any],
        is_disconnected: Callable[[], Awaitable[bool]],
    ) -> dict[str, Any]:
        """The plan's PlanResponse JSON, or an ApiError (429, 422, 503)."""
        s = self.settings
        if self.stopping:
            raise PlanFailed("the server is shutting down; retry later")
        if len(self.running) >= s.plan_concurrency:
            raise Busy(f"{s.plan_concurrency} plans are being computed; retry later")
        recv, send = _CTX.Pipe(duplex=False)
        # Both budgets count from here, on the one monotonic clock of the machine: the soft
        # one from the child's own start would leave less than plan_timeout_s − plan_work_s
        # to the hard one by what the fork and the child's set-up took (more under load).
        since = time.monotonic()
        args: ComputeArgs = (body, level1, s.plan_work_labels, s.plan_work_s, since)
        proc = _CTX.Process(target=_child, args=(send, args, s.plan_memory_mb << 20), daemon=True)
        self.running.add(proc)
        try:
            await run_in_threadpool(proc.start)
            send.close()
            kind, value = await self._wait(proc, recv, is_disconnected, since)
        finally:
            self.running.discard(proc)
            if proc.is_alive():
                proc.kill()
            await run_in_threadpool(proc.join)
            recv.close()
        if kind == "ok":
            plan: dict[str, Any] = value
            return plan
        if kind == "invalid":
            raise InvalidInput(*value)
        if kind == "memory":
            raise PlanFailed(f"the plan needs more than this server's {s.plan_memory_mb} MiB")
        raise PlanFailed("the planner failed; see the server's log")

    async def _wait(
        self,
        proc: multiprocessing.process.BaseProcess,
        recv: Connection,
        is_disconnected: Callable[[], Awaitable[bool]],
        since: float,
    ) -> tuple[str, Any]:
        deadline = since + self.settings.plan_timeout_s
        while True:
            dead = False
            if recv.poll():
                try:
                    answer: tuple[str, Any] = recv.recv()
                    return answer
                except EOFError:  # it ended without an answer: killed or crashed
                    dead = True
            elif not proc.is_alive():
                if recv.poll():
                    continue  # its answer came just before it ended
                dead = True
            if dead:
                if self.stopping:
                    raise PlanFailed("the server is shutting down; retry later")
                log.error("POST /plan: the planner process ended with code %s", proc.exitcode)
                raise PlanFailed("the planner stopped before it had a plan (out of memory?)")
            if time.monotonic() > deadline:
                raise PlanFailed(
                    f"the plan took longer than this server's {self.settings.plan_timeout_s:g} s"
                )
            if await is_disconnected():
                log.info("POST /plan: the client went away; its planner was stopped")
                raise PlanFailed("the client disconnected")
            await asyncio.sleep(POLL_S)
