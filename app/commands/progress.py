"""Progress of long commands: a bar on a terminal, one line per step in a log.

Click's progress bar prints only its label when the output is not a terminal (a CI log,
``nohup``, a pipe), so a long ``reproduce --seeds`` would show nothing for an hour; there
each finished step gets a line instead.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import typer


@contextmanager
def progress(total: int, label: str) -> Iterator[Callable[[str], None]]:
    """Yields ``step(note)``: call it once per finished step (the note shows in a log)."""
    if sys.stdout.isatty():
        with typer.progressbar(length=total, label=label, show_pos=True) as bar:
            yield lambda _note: bar.update(1)
        return
    done, t0 = 0, time.monotonic()

    def step(note: str) -> None:
        nonlocal done
        done += 1
        typer.echo(f"{label} {done}/{total} ({time.monotonic() - t0:.0f} s): {note}")

    yield step
