"""The run state machine: the statuses, the table of allowed transitions, one guarded UPDATE.

Every change of a run's status (by the API, the supervisor or the run's own task) is
:func:`transition`: one ``UPDATE runs ... WHERE id = ? AND status IN (from) [AND claim = ?]
[AND lease_expires_at < now]``, a compare-and-set that the database makes atomic. Two actors
racing on one run cannot both win: the loser changes nothing and, from the API, gets a 409.

``claim`` and ``lease_expires_at`` are the run's lease: the task executing a run holds it
under a fresh claim token and renews it while the day runs (app/execution/runner.py); a lease
not renewed in time has expired, and only then may another task take the run over.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import delete, select, update
from sqlalchemy.orm import Session

from app.db.models import EventRow, RunRow, utcnow
from app.db.session import rowcount
from app.errors import Conflict, NotFound
from app.status import RunStatus

Q, R, S, F, C, I = RunStatus  # noqa: E741 (the table below reads as a table)
ACTIVE = frozenset({Q, R})
STOPPED = frozenset({S, F, C, I})


@dataclass(frozen=True)
class Transition:
    """``sources`` → ``target``: who takes it and why (docs/service.md shows this table)."""

    sources: frozenset[RunStatus]
    target: RunStatus | None  # None: the row is deleted
    by: str


TRANSITIONS: dict[str, Transition] = {
    "claim": Transition(frozenset({Q}), R, "the run's task starts it"),
    "take_over": Transition(frozenset({R}), R, "a task resumes a run whose lease expired"),
    "succeed": Transition(frozenset({R}), S, "the run's task, its last day stored"),
    "fail": Transition(
        frozenset({Q, R}),
        F,
        "the run's task on an error; the supervisor on a day timeout or a task that "
        "could not start",
    ),
    "cancel": Transition(frozenset({Q}), C, "the API: a queued run stops at once"),
    "stop_cancelled": Transition(frozenset({R}), C, "the run's task, at a day boundary"),
    "interrupt": Transition(
        frozenset({Q, R}),
        I,
        "the run's task when its worker closes; the supervisor when its lease expired "
        "with no scheduler to resume it; the embedded cluster's shutdown",
    ),
    "resume": Transition(frozenset({F, C, I}), Q, "the API: go on from the last stored day"),
    "extend": Transition(STOPPED, Q, "the API: more days after the last one"),
    "delete": Transition(STOPPED, None, "the API: the run and its history"),
}


def transition(
    session: Session,
    run_id: int,
    action: str,
    *,
    claim: str | None = None,
    expired: bool = False,
    where: dict[str, Any] | None = None,
    values: dict[str, Any] | None = None,
    event: dict[str, Any] | None = None,
    strict: bool = False,
) -> bool:
    """Take ``action`` on run ``run_id`` if its status allows it; True if it did.

    ``claim``: only if the run is held under that claim (the task's own writes, the
    supervisor acting on what it saw); ``expired``: only if its lease has expired;
    ``where``: more column guards (equalities). ``values`` are set with the status; the
    lease is released on every status but ``running``. An event records the change.
    ``strict`` (the API): a transition that does not apply raises :class:`Conflict` (409),
    or :class:`NotFound` if the run is gone.
    """
    t = TRANSITIONS[action]
    guards = [RunRow.id == run_id, RunRow.status.in_([s.value for s in t.sources])]
    if claim is not None:
        guards.append(RunRow.claim == claim)
    if expired:
        guards.append(RunRow.lease_expires_at < utcnow())
    guards += [getattr(RunRow, k) == v for k, v in (where or {}).items()]
    if t.target is None:
        n = rowcount(session, delete(RunRow).where(*guards))
    else:
        changes: dict[str, Any] = {"status": t.target.value, "updated_at": utcnow()}
        if t.target is not R:
            changes |= {"claim": None, "lease_expires_at": None, "day_started_at": None}
        if t.target in (S, F, C):
            changes |= {"finished_at": utcnow(), "cancel_requested": False}
        n = rowcount(session, update(RunRow).where(*guards).values(**changes, **(values or {})))
    if n:
        if t.target is not None and t.target is not R:
            kind = "queued" if t.target is Q else "run_finished"
            data = {"status": t.target.value, "action": action, **(event or {})}
            session.add(EventRow(run_id=run_id, kind=kind, day=None, data=data))
        return True
    if strict:
        refuse(session, run_id, action)
    return False


def refuse(session: Session, run_id: int, action: str) -> None:
    """Raise why ``action`` does not apply to the run now: 404 if gone, else 409."""
    status = session.scalar(select(RunRow.status).where(RunRow.id == run_id))
    if status is None:
        raise NotFound(f"run {run_id} not found")
    allowed = ", ".join(sorted(TRANSITIONS[action].sources))
    raise Conflict(f"run {run_id} is {status}; {action} applies to a run that is {allowed}")


def request_cancel(session: Session, run_id: int) -> None:
    """Cancel: a queued run at once; a running one is flagged, and its task stops at the end
    of the day in progress (cancel is cooperative: a day is never cut short)."""
    if transition(session, run_id, "cancel"):
        return
    n = rowcount(
        session,
        update(RunRow)
        .where(RunRow.id == run_id, RunRow.status == R.value)
        .values(cancel_requested=True),
    )
    if not n:
        refuse(session, run_id, "cancel")


def lease_expired(expires: datetime | None, now: datetime | None = None) -> bool:
    return expires is None or expires < (now or utcnow())
