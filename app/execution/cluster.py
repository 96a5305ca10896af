"""Dask ``distributed``: where runs execute, on one laptop or a cluster.

One executor for both: :func:`connect` gives a :class:`~distributed.Client` of either an
embedded :class:`~distributed.LocalCluster` (worker processes, one thread each: the engine is
CPU-bound Python and would share the GIL otherwise) or an existing scheduler
(``tcp://HOST:8786``, started with ``dask scheduler``; workers ``dask worker``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os
from collections.abc import Iterator
from contextlib import contextmanager

from distributed import Client, LocalCluster, WorkerPlugin

from app.logs import JsonLogsPlugin


class _Nice(WorkerPlugin):
    """Lower the worker process's CPU priority (the API's threads come first)."""

    def __init__(self, nice: int) -> None:
        self.nice = nice

    def setup(self, worker: object) -> None:
        if self.nice and hasattr(os, "nice"):
            os.nice(self.nice)


class _NoProfiler(WorkerPlugin):
    """Stop Dask's statistical profiler on a worker: it samples the running task's stack every
    10 ms, which cost a 20-day run 15-25 % of its wall time (docs/benchmarks.md, cluster)."""

    def setup(self, worker: object) -> None:
        for name in ("profile", "profile-cycle"):
            callback = getattr(worker, "periodic_callbacks", {}).pop(name, None)
            if callback is not None:
                callback.stop()


# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 4 << 20  # bytes; a paper run's faults fell to ~1.5 % with it (see below)


def set_malloc_thresholds() -> bool:
    """Raise glibc's mmap threshold to ``MMAP_THRESHOLD`` and its trim threshold to twice it
    (glibc's own rule when it adjusts them itself); False where the C library has no
    ``mallopt`` (not glibc: macOS, musl), which then keeps its own policy.

    Why: Dask's nanny starts every worker with ``MALLOC_TRIM_THRESHOLD_=65536``
    (``distributed.nanny.pre-spawn-environ``), which also freezes glibc's mmap threshold at
    its initial 128 KiB. MUMPS then gets its factorisation workspace, at every IPOPT
    iteration of the batch solve, as fresh pages from the kernel: a 20-day paper run in a
    worker took ~292k minor faults and 1.95 s of system time, with these thresholds ~4.5k and
    0.46 s, 7 % of the run's CPU (bench/bench_worker_malloc.py, section ``worker-malloc`` of
    docs/benchmarks.md). The run's numbers do not depend on it (the same traversal digest)."""
    name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(name) if name else None
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None:
        return False
    mmap_ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)
    return bool(mmap_ok and mallopt(_M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))


class _MallocThresholds(WorkerPlugin):
    """:func:`set_malloc_thresholds` on a worker (embedded or ``dask worker``)."""

    def setup(self, worker: object) -> None:
        set_malloc_thresholds()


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


def register_plugins(client: Client, json_logs: bool = False) -> None:
    """The service's plugins on every worker of ``client``'s scheduler, also those that join
    later (DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False in a worker's environment never
    starts the profiler); ``json_logs``: the run tasks' log lines as JSON (app/logs.py). The
    scheduler keeps them in memory only: after a restart it has none, so the supervisor
    registers them again when it finds another scheduler."""
    client.register_plugin(_NoProfiler(), name="hierctl-no-profiler")
    client.register_plugin(_MallocThresholds(), name="hierctl-malloc-thresholds")
    if json_logs:
        client.register_plugin(JsonLogsPlugin(), name=JsonLogsPlugin.name)


@contextmanager
def connect(
    scheduler: str | None,
    workers: int = 2,
    nice: int = 0,
    timeout: str | float = "30s",
    json_logs: bool = False,
) -> Iterator[Client]:
    """A client of ``scheduler``, or of an embedded cluster of ``workers`` processes (closed
    with the block). ``nice`` applies to the embedded workers only: an external cluster's
    workers are its operator's to tune. ``timeout``: how long to keep trying ``scheduler``
    before the ``OSError`` (a refused port is retried, so a typo costs all of it)."""
    cluster = None if scheduler else embedded_cluster(workers, nice)
    client = Client(scheduler, timeout=timeout) if scheduler else Client(cluster)
    try:
        register_plugins(client, json_logs)
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


class SchedulerUnreachable(ConnectionError):
    """``--scheduler`` names no reachable Dask scheduler (refused, timed out, not an address)."""


CONNECT_TIMEOUT = "30s"  # to an external scheduler; read at each call (tests shorten it)
