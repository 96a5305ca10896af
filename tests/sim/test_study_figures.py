"""The study figures: three PNG files from analyse's output, also for a degenerate study."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.figures import study as figures
from sim.findings import RunOutline
from sim.study import StudyRun, analyse, rate

NAMES = ["study_fail_rate.png", "study_served.png", "study_first_failure.png"]


def _run(seed: int, p_e: float, replan: str, population: str, strand_day: int = 0) -> StudyRun:
    strands = [int(d + 1 == strand_day) for d in range(6)]
    planned = [12 + seed + d for d in range(6)]
    return StudyRun(seed, p_e, replan, population,
                    RunOutline(planned, [6, 6], strands, strands, planned), 2)  # fmt: skip


def _written(paths: list[Path], out: Path) -> None:
    assert [p.name for p in paths] == NAMES
    for p in paths:
        assert p.parent == out and p.stat().st_size > 1000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_study_of_several_cells(tmp_path) -> None:
    runs = [
        _run(s, pe, mode, pop, strand_day=(s + 2) * (pe < 0.9))
        for pop in ("all", "conditioned")
        for pe in (0.5, 0.95)
        for mode in ("never", "on_divergence")
        for s in range(3)
    ]
    stats = json.loads(json.dumps(analyse(runs, max_fail_rate=0.05)))  # as read back
    _written(figures.plot(stats, tmp_path / "many"), tmp_path / "many")


@pytest.mark.parametrize("empty_cell", [False, True])
def test_a_single_cell_without_failures(tmp_path, empty_cell: bool) -> None:
    stats = analyse([_run(0, 0.8, "never", "conditioned")])
    if empty_cell:  # a cell with no world at all, as a stored study might hold one
        cell = stats["populations"]["conditioned"]["cells"]["0.8"]["never"]
        cell.update(n_worlds=0, served_per_day=[], planned_per_day=[], fail_rate=rate(0, 0),
                    first_failure_day={"days": {}, "none": 0})  # fmt: skip
    _written(figures.plot(stats, tmp_path), tmp_path)


def test_no_runs_at_all(tmp_path) -> None:
    _written(figures.plot(analyse([]), tmp_path), tmp_path)
