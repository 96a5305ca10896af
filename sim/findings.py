"""The paper's findings (Sec. VI) as checks on the runs of one world: the one home of the criteria.

The paper reports, on its world (Sec. VI, Fig. 3 and 4): each vehicle serves six customers
on day 1; with P_E = 0.95 the number served rises over 20 days and no plan fails; with
P_E = 0.5 it "initially increases very quickly" and a plan fails on day 8. Our re-planning
mode adds one: re-planning on divergence at P_E = 0.5 fails fewer vehicle-days than planning
once a day. As checks (the thresholds are ours where the paper gives a picture, not a number):

- ``d1``: every vehicle's day-1 plan serves 6 ± 1.5 customers;
- ``rise`` (P_E 0.95): the mean customers planned over the last 5 days exceed day 1's;
- ``safe`` (P_E 0.95): no vehicle runs out of charge in 20 days;
- ``fast`` (P_E 0.5): Σ customers planned over days 2–7 exceed P_E 0.95's (day 2 is the
  first that can learn, eq. (pe) needs two samples; day 7 the paper's "first seven days");
- ``fail`` (P_E 0.5): a vehicle runs out of charge within the first 14 days ("two weeks");
- ``ondiv`` (P_E 0.5): fewer failed vehicle-days with ``on_divergence`` than ``never`` over
  the days both ran. A failure is any of the engine's: out of charge, late, not back at the
  depot; a re-plan that turns a strand into a late return has not avoided a failure.

Each criterion is one function of one run (:func:`day1_ok`, :func:`rises`, :func:`safe`,
:func:`fails_by`) or of two runs of one world (:func:`faster`, :func:`fewer_failures`), so
:func:`paper_findings` (one world) and ``sim.study`` (rates over many worlds, any P_E) decide
alike. A check a run is too short to decide (``rise`` before day 6, ``fast`` before day 7,
``fail`` without a failure before day 14, ``safe`` without one before day 20, ``ondiv`` with
no failure in either run) or that needs a run not given (``ondiv``) is ``None``, not a pass or
a fail.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from sim.results import RunResult

DAY1_CUSTOMERS, DAY1_TOLERANCE = 6.0, 1.5
RISE_WINDOW = 5  # last days averaged for `rise`
FAST_DAYS = (2, 7)  # days summed for `fast`, inclusive
FAIL_BY = 14  # `fail`: out of charge on or before this day
SAFE_DAYS = 20  # `safe`: the paper's run, with no vehicle out of charge
PE_SLOW, PE_FAST = 0.95, 0.5  # the paper's two confidences: safe and slow, fast and failing

MARKS = {True: "✓", False: "✗", None: "–"}  # passed, failed, undecided

CHECKS: dict[str, str] = {
    "d1": "day-1 customers per vehicle about six (6 ± 1.5)",
    "rise": "P_E 0.95: customers planned rise (last 5 days' mean above day 1)",
    "safe": "P_E 0.95: no vehicle runs out of charge in 20 days",
    "fast": "P_E 0.5 rises faster at first (Σ planned on days 2–7 above P_E 0.95's)",
    "fail": "P_E 0.5: a plan fails (out of charge) within the first 14 days",
    "ondiv": "P_E 0.5: on_divergence fails fewer vehicle-days than never",
}


@dataclass(frozen=True)
class RunOutline:
    """What the checks read from one run (plain lists: cheap to send between processes)."""

    planned: Sequence[int]  # customers planned per day (fleet)
    day1: Sequence[int]  # customers planned per vehicle on day 1
    strands: Sequence[int]  # vehicles out of charge per day
    failures: Sequence[int]  # vehicles failed per day: out of charge, late or not returned
    served: Sequence[int] = ()  # customers served per day (fleet); () if not recorded

    @classmethod
    def of(cls, result: RunResult) -> RunOutline:
        return cls(
            planned=result.planned_per_day(),
            day1=[v.customers_planned for v in result.days[0].vehicles],
            strands=[d.stranded for d in result.days],
            failures=[d.failures for d in result.days],
            served=result.served_per_day(),
        )

    @property
    def first_strand(self) -> int | None:
        """The first day (from 1) a vehicle ran out of charge, None if none did."""
        return next((i + 1 for i, s in enumerate(self.strands) if s), None)

    @property
    def first_failure(self) -> int | None:
        """The first day (from 1) a vehicle failed in any way, None if none did."""
        return next((i + 1 for i, f in enumerate(self.failures) if f), None)


def day1_ok(o: RunOutline) -> bool:
    """``d1``: every vehicle's day-1 plan serves DAY1_CUSTOMERS ± DAY1_TOLERANCE."""
    return all(abs(x - DAY1_CUSTOMERS) <= DAY1_TOLERANCE for x in o.day1)


def late_mean(o: RunOutline) -> float | None:
    """Mean customers planned over the last RISE_WINDOW days; None if the run is not longer."""
    if len(o.planned) <= RISE_WINDOW:
        return None
    return sum(o.planned[-RISE_WINDOW:]) / RISE_WINDOW


def rises(o: RunOutline) -> bool | None:
    """``rise``: the last days' mean planned above day 1's (None: too short to tell)."""
    late = late_mean(o)
    return None if late is None else late > o.planned[0]


def safe(o: RunOutline) -> bool | None:
    """``safe``: no vehicle out of charge in the paper's SAFE_DAYS, not a longer run's; None
    while none has been but the run is shorter."""
    s = o.strands[:SAFE_DAYS]
    if not any(s) and len(s) < SAFE_DAYS:
        return None
    return not any(s)


def fails_by(o: RunOutline, day: int = FAIL_BY) -> bool | None:
    """``fail``: a vehicle out of charge on or before ``day``; None while none has been but the
    run is shorter (it still could)."""
    first = o.first_strand
    if first is None and len(o.strands) < day:
        return None
    return first is not None and first <= day


def early_planned(o: RunOutline) -> int | None:
    """Σ customers planned over FAST_DAYS (inclusive); None if the run is shorter."""
    lo, hi = FAST_DAYS
    return sum(o.planned[lo - 1 : hi]) if len(o.planned) >= hi else None


def faster(b: RunOutline, a: RunOutline) -> bool | None:
    """``fast``: ``b`` planned more than ``a`` over FAST_DAYS (a tie is not faster)."""
    fb, fa = early_planned(b), early_planned(a)
    return None if fa is None or fb is None else fb > fa


def common_days(d: RunOutline, b: RunOutline) -> int:
    """The days both runs have: a run that stopped early is compared on its days only."""
    return min(len(d.failures), len(b.failures))


def fewer_failures(d: RunOutline, b: RunOutline) -> bool | None:
    """``ondiv``: ``d`` failed fewer vehicle-days than ``b`` over the days both ran; None when
    neither failed on those days (0 vs 0 shows nothing about re-planning, as ``fail`` without
    a failure is undecided)."""
    m = common_days(d, b)
    nd, nb = sum(d.failures[:m]), sum(b.failures[:m])
    return None if nd == nb == 0 else nd < nb


@dataclass(frozen=True)
class Findings:
    """Per check: passed (True / False, None = undecided) and what was measured."""

    passed: dict[str, bool | None]
    measured: dict[str, str]

    def lines(self) -> list[str]:
        """One line per check: ✓ / ✗ / – , the check, what was measured."""
        return [f"{MARKS[self.passed[k]]} {k:<5} {CHECKS[k]}: {self.measured[k]}" for k in CHECKS]


def paper_findings(
    pe095: RunOutline, pe05: RunOutline, on_divergence: RunOutline | None = None
) -> Findings:
    """The checks of this module on one world: P_E 0.95 and 0.5 planned once a day (`never`),
    and optionally P_E 0.5 with `on_divergence`."""
    a, b = pe095, pe05
    passed: dict[str, bool | None] = {}
    measured: dict[str, str] = {}

    passed["d1"] = day1_ok(a)
    measured["d1"] = "/".join(map(str, a.day1))

    passed["rise"], late = rises(a), late_mean(a)
    if late is not None:
        measured["rise"] = f"day 1 {a.planned[0]}, last {RISE_WINDOW} days {late:.1f}"
    else:
        measured["rise"] = f"needs more than {RISE_WINDOW} days, ran {len(a.planned)}"

    s = a.strands[:SAFE_DAYS]
    passed["safe"] = safe(a)
    measured["safe"] = f"{sum(s)} vehicle-days out of charge in {len(s)} days"
    if passed["safe"] is None:  # none yet, but the paper's claim is 20 days
        measured["safe"] += f"; needs {SAFE_DAYS} to show it"

    lo, hi = FAST_DAYS
    passed["fast"], fa, fb = faster(b, a), early_planned(a), early_planned(b)
    if passed["fast"] is not None:
        measured["fast"] = f"days {lo}–{hi}: {fb} at P_E 0.5, {fa} at 0.95"
    else:
        measured["fast"] = f"needs {hi} days, ran {len(b.planned)}"

    first = b.first_strand
    passed["fail"] = fails_by(b)
    if passed["fail"] is None:  # no failure yet, but it still could
        measured["fail"] = f"none in {len(b.strands)} days; needs {FAIL_BY} to rule it out"
    else:
        measured["fail"] = f"first on day {first}" if first else f"none in {len(b.strands)} days"

    if on_divergence is None:
        passed["ondiv"], measured["ondiv"] = None, "no on_divergence run"
    else:
        d, m = on_divergence, common_days(on_divergence, b)
        nd, nv = sum(d.failures[:m]), sum(b.failures[:m])
        sd, sv = sum(d.strands[:m]), sum(b.strands[:m])
        passed["ondiv"] = fewer_failures(d, b)
        measured["ondiv"] = (
            f"{nd} failed ({sd} out of charge) with on_divergence, {nv} ({sv}) with never"
            f" over the {m} day{'' if m == 1 else 's'} both ran"
        )
    return Findings(passed, measured)
