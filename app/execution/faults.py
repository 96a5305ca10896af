"""Test-only fault injection: a run task that pauses between two days, or a worker that dies.

``HIERCTL_TEST_FAULT`` is read by the run task from its Dask worker's environment: no service
setting, no run config field (no result or digest sees it), nothing the API can set. Rules,
comma-separated: ``pause@day=D`` (after day D the task waits, its lease renewed, until the
``@until=PATH`` file exists, a cancel is requested, its worker closes or its lease is lost)
and ``crash@day=D`` (after day D, on the run's first claim since queued, the worker kills
itself with SIGKILL), each limited by ``@seed=S`` and ``@run=ID`` if given. D is the day
before the run's first for "after its start"; no rule applies after its last day. Why and
how the tests use it: docs/service.md, *Tests*. Example:
``HIERCTL_TEST_FAULT=crash@day=2@seed=902,pause@day=1@seed=904@until=/tmp/go``.
"""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass

VARIABLE = "HIERCTL_TEST_FAULT"
ACTIONS = ("pause", "crash")
KEYS = {"day", "seed", "run", "until"}


@dataclass(frozen=True)
class Fault:
    action: str
    day: int
    seed: int | None = None
    run: int | None = None
    until: str | None = None

    def applies(self, day: int, run_id: int, seed: int) -> bool:
        return self.day == day and self.seed in (None, seed) and self.run in (None, run_id)


def parse(spec: str) -> list[Fault]:
    """The rules of a ``HIERCTL_TEST_FAULT`` value; a malformed rule is a ValueError."""
    faults = []
    for rule in filter(None, (r.strip() for r in spec.split(","))):
        action, *parts = rule.split("@")
        fields = dict(p.partition("=")[::2] for p in parts)
        if action not in ACTIONS or "day" not in fields or set(fields) - KEYS:
            raise ValueError(f"{VARIABLE}: {rule!r} is not ACTION@day=D[@seed=S][@run=ID]"
                             "[@until=PATH]")  # fmt: skip
        seed, run = fields.get("seed"), fields.get("run")
        faults.append(Fault(action, int(fields["day"]), None if seed is None else int(seed),
                            None if run is None else int(run), fields.get("until")))  # fmt: skip
    return faults


def between_days(
    day: int, last: int, run_id: int, seed: int, attempt: int, released: Callable[[], bool]
) -> None:
    """Apply the rules for the gap after ``day`` of run ``run_id`` (of ``seed``, ending at
    day ``last``, on its ``attempt``-th claim since queued). ``released()``: a pause's other
    ways out (cancel, closing worker, lost lease)."""
    if day >= last:
        return
    for f in parse(os.environ.get(VARIABLE, "")):
        if not f.applies(day, run_id, seed):
            continue
        if f.action == "crash" and attempt == 1:
            os.kill(os.getpid(), signal.SIGKILL)
        if f.action == "pause":
            while not (f.until and os.path.exists(f.until)) and not released():
                time.sleep(0.1)
