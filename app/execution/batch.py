"""Plain engine calls as Dask tasks, for the CLI and the benchmarks (``reproduce --seeds``).

Not the service's run lifecycle (runs stored in the database, app/execution/supervisor.py): here a
task's result comes back to the caller, and nothing is stored. Also the two things every
command that starts an embedded cluster needs: a Ctrl-C that reaches only the command, and
workers that stop at once when it leaves.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Generator, Iterator, Sequence
from contextlib import ExitStack, contextmanager, nullcontext, suppress
from typing import Any, TypeVar

from distributed import Client, Future, as_completed

from app.execution import cluster

R = TypeVar("R")


def kill_embedded_workers(client: Client) -> None:
    """SIGKILL the worker processes of an embedded cluster so closing it does not wait (the
    command's Ctrl-C: it exits next).

    A nanny asks its worker to finish the task in flight and kills it only 4 s later (with a
    warning); a run takes minutes. ``close_gracefully`` first, or the nanny would restart the
    killed worker. An external cluster's workers are not ours: its runs are cancelled only.
    """
    # the comms to the killed workers close under this process's scheduler and client, which
    # distributed logs with their tracebacks (batched, comm, core): an expected end on Ctrl-C
    # (callers exit next), so only errors of distributed's own are shown from here on
    for name in ("distributed", "tornado"):
        logging.getLogger(name).setLevel(logging.ERROR)
    local = getattr(client, "cluster", None)
    for nanny in list(getattr(local, "workers", {}).values()):
        pid = getattr(nanny, "pid", None)
        if pid is None:
            continue
        nanny.close_gracefully(reason="hierctl-interrupted")
        with suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)


@contextmanager
def ctrl_c_for_us_only() -> Iterator[None]:
    """Block SIGINT while the embedded cluster starts: its threads and the worker processes
    they spawn inherit the mask, so a terminal's Ctrl-C (sent to the whole process group)
    reaches only this process, which kills the workers, instead of each worker dying on its
    own with a traceback. A Ctrl-C meanwhile is delivered on leaving the block."""
    if not hasattr(signal, "pthread_sigmask") or (
        threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def run_on_dask(
    fn: Callable[..., R], tasks: Sequence[tuple[Any, ...]], scheduler: str | None, jobs: int
) -> Generator[tuple[int, R], None, None]:
    """``fn(*task)`` for each task as one Dask task; ``(index, result)`` as each finishes.

    On an embedded cluster of ``jobs`` single-threaded processes, or on ``scheduler``'s
    workers (which need hierctl installed). Leaving early (an interrupt, a failed run, the
    caller closing the generator) cancels the rest and kills embedded workers at once.
    Raises :class:`SchedulerUnreachable` before any task if ``scheduler`` cannot be reached.
    """
    with ExitStack() as stack:
        try:
            with nullcontext() if scheduler else ctrl_c_for_us_only():
                client = stack.enter_context(
                    cluster.connect(scheduler, jobs, timeout=cluster.CONNECT_TIMEOUT)
                )
        except (OSError, ValueError) as e:
            if not scheduler:
                raise
            raise cluster.SchedulerUnreachable(f"no Dask scheduler at {scheduler}: {e}") from None
        futures: list[Future[R]] = []
        try:
            if tasks:
                futures = client.map(fn, *zip(*tasks, strict=True), pure=False)
            index = {f.key: i for i, f in enumerate(futures)}
            for f in as_completed(futures):
                yield index[f.key], f.result()
        except BaseException:
            client.cancel(futures)
            kill_embedded_workers(client)
            raise
