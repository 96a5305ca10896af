"""HIERCTL_TEST_FAULT (app/execution/faults.py): its rules, and which gap between days each
applies to."""

from __future__ import annotations

import pytest

from app.execution import faults
from app.execution.faults import Fault


def test_rules_parse_with_their_optional_limits() -> None:
    got = faults.parse("crash@day=3@seed=3@run=1, pause@day=0@seed=0@until=/tmp/go,")
    assert got == [Fault("crash", 3, 3, 1), Fault("pause", 0, 0, None, "/tmp/go")]
    assert faults.parse("") == []
    for bad in ("pause", "stop@day=1", "pause@day=1@when=2"):
        with pytest.raises(ValueError, match="ACTION@day=D"):
            faults.parse(bad)
    for empty in ("crash@day=1@seed=", "crash@day=1@run="):  # not a rule that never applies
        with pytest.raises(ValueError, match="invalid literal"):
            faults.parse(empty)


def test_a_pause_holds_until_released_and_never_after_the_last_day(monkeypatch) -> None:
    monkeypatch.setenv(faults.VARIABLE, "pause@day=2@seed=7")
    asked: list[int] = []

    def released() -> bool:
        asked.append(1)
        return len(asked) >= 3

    faults.between_days(2, 5, run_id=1, seed=8, attempt=1, released=released)  # other seed
    faults.between_days(1, 5, run_id=1, seed=7, attempt=1, released=released)  # other day
    faults.between_days(2, 2, run_id=1, seed=7, attempt=1, released=released)  # last day
    assert asked == []
    faults.between_days(2, 5, run_id=1, seed=7, attempt=1, released=released)
    assert len(asked) == 3


def test_a_crash_only_strikes_the_first_claim(monkeypatch) -> None:
    monkeypatch.setenv(faults.VARIABLE, "crash@day=1@run=4")
    killed: list[int] = []
    monkeypatch.setattr(faults.os, "kill", lambda pid, sig: killed.append(sig))
    faults.between_days(1, 3, run_id=4, seed=0, attempt=2, released=lambda: True)
    faults.between_days(1, 3, run_id=5, seed=0, attempt=1, released=lambda: True)
    assert killed == []
    faults.between_days(1, 3, run_id=4, seed=0, attempt=1, released=lambda: True)
    assert killed == [faults.signal.SIGKILL]
