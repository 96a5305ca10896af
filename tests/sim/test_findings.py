"""The paper's findings as checks: each criterion decides on the numbers it names."""

from __future__ import annotations

from sim.findings import CHECKS, RunOutline, paper_findings


def _run(
    planned: list[int], day1: list[int] | None = None, strand_days: tuple = (), late_days=()
) -> RunOutline:
    strands = [int(d + 1 in strand_days) for d in range(len(planned))]
    late = [int(d + 1 in late_days) for d in range(len(planned))]
    return RunOutline(
        planned, day1 or [6, 6], strands, [s + x for s, x in zip(strands, late, strict=True)]
    )


def test_the_papers_story_passes_every_check() -> None:
    a = _run([12, 12, 13, 13, 14, 14, 15, 15, 16, 16] + [16] * 10)  # 0.95: slow, safe
    b = _run([12, 12, 15, 16, 17, 17, 17] + [17] * 13, strand_days=(8,))  # 0.5: fast, fails
    c = _run(list(b.planned))  # on_divergence: no strand
    f = paper_findings(a, b, c)
    assert f.passed == dict.fromkeys(CHECKS, True)
    assert f.measured["fail"] == "first on day 8"
    assert [line.split()[:2] for line in f.lines()] == [["✓", k] for k in CHECKS]


def test_each_check_fails_on_its_own_numbers() -> None:
    a = _run([12] * 20, day1=[8, 6], strand_days=(3,))
    b = _run([12] * 20, strand_days=(15,))
    c = _run([12] * 20, strand_days=(15,))
    f = paper_findings(a, b, c)
    assert f.passed == {"d1": False, "rise": False, "safe": False, "fast": False,
                        "fail": False, "ondiv": False}  # fmt: skip
    # the edges of each threshold
    assert paper_findings(_run([12] * 20, day1=[7, 5]), b).passed["d1"]  # within 6 ± 1.5
    assert paper_findings(_run([12] * 19 + [20]), b).passed["rise"]  # mean 13.6 > 12
    assert paper_findings(a, _run([12] * 20, strand_days=(14,))).passed["fail"]
    tie = [12, 12, 13, 13, 13, 13, 13] + [13] * 13
    assert not paper_findings(_run(tie), _run(tie)).passed["fast"]  # equal is not faster


def test_undecidable_checks_are_none_not_a_pass() -> None:
    short = _run([4, 4, 5])
    f = paper_findings(short, short)
    assert f.passed["rise"] is None and f.passed["fast"] is None
    assert f.passed["ondiv"] is None and f.measured["ondiv"] == "no on_divergence run"
    # no failure in 3 days cannot rule out one within 14 (nor show 20 safe days); a
    # failure on day 2 decides both
    assert f.passed["safe"] is None
    assert paper_findings(_run([4, 4, 5], strand_days=(2,)), short).passed["safe"] is False
    assert f.passed["fail"] is None and f.measured["fail"].startswith("none in 3 days")
    assert paper_findings(short, _run([4, 4, 5], strand_days=(2,))).passed["fail"] is True
    assert f.lines()[1].startswith("– rise")


def test_ondiv_counts_every_failure_not_only_strands() -> None:
    """Re-planning that turns a strand into a late return has not avoided a failure."""
    a = _run([12] * 20)
    never = _run([12] * 20, strand_days=(3, 9))
    assert paper_findings(a, never, _run([12] * 20, strand_days=(3,))).passed["ondiv"]
    late = paper_findings(a, never, _run([12] * 20, strand_days=(3,), late_days=(9,)))
    assert late.passed["ondiv"] is False
    assert (
        late.measured["ondiv"] == "2 failed (1 out of charge) with on_divergence, 2 (2) with never"
        " over the 20 days both ran"
    )
    # over the days both ran: a run that stopped early is not better for it
    assert paper_findings(a, never, _run([12] * 2)).passed["ondiv"] is None  # 0 vs 0 by day 2
    assert paper_findings(a, never, _run([12] * 5)).passed["ondiv"]  # 0 vs 1 by day 5


def test_safe_is_about_the_first_20_days() -> None:
    b = _run([12] * 25, strand_days=(8,))
    f = paper_findings(_run([12] * 25, strand_days=(23,)), b)
    assert f.passed["safe"] is True
    assert f.measured["safe"] == "0 vehicle-days out of charge in 20 days"
    assert paper_findings(_run([12] * 25, strand_days=(20,)), b).passed["safe"] is False


def test_ondiv_with_no_failure_in_either_run_is_undecided() -> None:
    """0 vs 0 failed vehicle-days says nothing about re-planning: undecided, as ``fail``."""
    a, never, ondiv = _run([12] * 5), _run([12] * 5), _run([12] * 3)
    f = paper_findings(a, never, ondiv)
    assert f.passed["ondiv"] is None
    assert f.measured["ondiv"].endswith("0 (0) with never over the 3 days both ran")
    assert f.lines()[-1].startswith("– ondiv")
    # one failure on either side decides it
    assert paper_findings(a, _run([12] * 5, strand_days=(2,)), ondiv).passed["ondiv"] is True
    assert paper_findings(a, never, _run([12] * 3, late_days=(1,))).passed["ondiv"] is False
