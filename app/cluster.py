"""Dask ``distributed``: where runs execute, on one laptop or a cluster.

One executor for both: :func:`connect` gives a :class:`~distributed.Client` of either an
embedded :class:`~distributed.LocalCluster` (worker processes, one thread each: the engine is
CPU-bound Python and would share the GIL otherwise) or an existing scheduler
(``tcp://HOST:8786``, started with ``dask scheduler``; workers ``dask worker``).
"""

from __future__ import annotations

import logging
import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager, nullcontext, suppress
from typing import Any, TypeVar

from distributed import Client, Future, LocalCluster, WorkerPlugin, as_completed

log = logging.getLogger("hierctl.cluster")
R = TypeVar("R")


class _Nice(WorkerPlugin):
    """Lower the worker process's CPU priority (the API's threads come first)."""

    def __init__(self, nice: int) -> None:
        self.nice = nice

    def setup(self, worker: object) -> None:
        if self.nice and hasattr(os, "nice"):
            os.nice(self.nice)


def embedded_cluster(workers: int, nice: int = 0) -> LocalCluster:
    """A ``LocalCluster`` of ``workers`` processes with one thread each, on loopback only.

    Its scheduler's HTTP server (which Dask always starts) on a free loopback port, not 8787,
    which another cluster or server may hold; ``spawn``ed workers that share nothing with the
    caller (no forked sockets, locks or database connections).
    """
    if workers < 1:
        raise ValueError(f"workers: need at least 1, got {workers}")
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address="127.0.0.1:0",
        silence_logs=logging.WARNING,
    )
    if nice:  # on every worker, also those its nannies start later
        with Client(cluster) as client:
            client.register_plugin(_Nice(nice), name="hierctl-nice")
    return cluster


@contextmanager
def connect(
    scheduler: str | None, workers: int = 2, nice: int = 0, timeout: str | float = "30s"
) -> Iterator[Client]:
    """A client of ``scheduler``, or of an embedded cluster of ``workers`` processes (closed
    with the block). ``nice`` applies to the embedded workers only: an external cluster's
    workers are its operator's to tune. ``timeout``: how long to keep trying ``scheduler``
    before the ``OSError`` (a refused port is retried, so a typo costs all of it)."""
    if scheduler:
        client = Client(scheduler, timeout=timeout)
        try:
            yield client
        finally:
            client.close()
        return
    cluster = embedded_cluster(workers, nice)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


class SchedulerUnreachable(ConnectionError):
    """``--scheduler`` names no reachable Dask scheduler (refused, timed out, not an address)."""


CONNECT_TIMEOUT = "30s"  # to an external scheduler; read at each call (tests shorten it)


def kill_embedded_workers(client: Client) -> None:
    """SIGKILL the worker processes of an embedded cluster so closing it does not wait.

    A nanny asks its worker to finish the task in flight and kills it only 4 s later (with a
    warning); a run takes minutes. ``close_gracefully`` first, or the nanny would restart the
    killed worker. An external cluster's workers are not ours: its runs are cancelled only.
    """
    cluster = getattr(client, "cluster", None)
    for nanny in list(getattr(cluster, "workers", {}).values()):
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
) -> Iterator[tuple[int, R]]:
    """``fn(*task)`` for each task as one Dask task; ``(index, result)`` as each finishes.

    On an embedded cluster of ``jobs`` single-threaded processes, or on ``scheduler``'s
    workers (which need hierctl installed). Leaving early (an interrupt, a failed run, the
    caller closing the generator) cancels the rest and kills embedded workers at once.
    Raises :class:`SchedulerUnreachable` before any task if ``scheduler`` cannot be reached.
    """
    with ExitStack() as stack:
        try:
            with nullcontext() if scheduler else ctrl_c_for_us_only():
                client = stack.enter_context(connect(scheduler, jobs, timeout=CONNECT_TIMEOUT))
        except (OSError, ValueError) as e:
            if not scheduler:
                raise
            raise SchedulerUnreachable(f"no Dask scheduler at {scheduler}: {e}") from None
        futures: list[Future] = []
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
