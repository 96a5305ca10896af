"""Test-only fault injection: a run task that pauses between two days, or a worker that dies.

The service's tests of cancels, take-overs and locked databases need a run that is
*certainly* still running, or a worker that dies at a known day; without this they raced the
engine (and skipped when they lost). ``HIERCTL_TEST_FAULT`` is read by the run task on the
Dask worker (:mod:`app.runner`), from the worker's own environment: it is no setting of the
service, no field of a run's config (so no result or digest sees it), and nothing the API
accepts can set it. Leave it unset outside tests.

Its value is rules separated by commas, each ``ACTION@day=D`` with optional ``@seed=S`` and
``@run=ID`` (only runs of that seed, of that id) and ``@until=PATH``, applied between day D
and day D + 1 (D = the day before the run's first: after its start, before any day), never
after the run's last day:

- ``pause@day=D``: the task waits, its lease renewed and the run ``running``, until the file
  PATH exists, a cancel is requested, its worker closes or its lease is lost;
- ``crash@day=D``: on the run's first claim since queued only, the worker process kills itself with
  SIGKILL (no cleanup, as the OOM killer would); the run is then taken over and resumed.

Example: ``HIERCTL_TEST_FAULT=crash@day=2@seed=902,pause@day=1@seed=904@until=/tmp/go``.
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
        faults.append(Fault(action, int(fields["day"]), seed and int(seed), run and int(run),
                            fields.get("until")))  # fmt: skip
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
