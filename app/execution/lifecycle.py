"""The run state machine: the statuses, the table of allowed transitions, one guarded UPDATE,
and the named operations every caller takes (the lease API).

Every change of a run's status (by the API, the supervisor or the run's own task) is
:func:`transition`: one ``UPDATE runs ... WHERE id = ? AND status IN (from) [AND claim = ?]
[AND lease_expires_at < now]``, a compare-and-set that the database makes atomic. Two actors
racing on one run cannot both win: the loser changes nothing and, from the API, gets a 409.

``claim`` and ``lease_expires_at`` are the run's lease: the task executing a run holds it
under a fresh claim token and renews it while the day runs (app/execution/runner.py); a lease
not renewed in time has expired, and only then may another task take the run over.

The callers never compose guards; each takes a named operation. A run enters the machine
by ``create_queued`` (its row and its "queued" event). Its task ``acquire``-s a queued run's
lease, ``renew``-s it, ``take_over``-s a run whose lease expired, and ``finish``-es the run
while it holds the lease. The supervisor ``expire``-s a run whose lease expired with nobody
to take it over, ``fail_queued``-s a run whose task could not start, ``interrupt``-s its
runs on an embedded cluster's shutdown and ``auto_resume``-s a run the scheduler's loss
interrupted (``scheduler_loss_resumes`` tells which, from the run's events). The API
``requeue``-s (resume, extend), ``request_cancel``-s and ``delete``-s.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any, Literal

from sqlalchemy import delete as delete_rows
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.db.models import EventRow, RunRow, utcnow
from app.db.session import rowcount
from app.errors import Conflict, NotFound
from app.status import RunStatus

Q, R, S, F, C, I = RunStatus  # noqa: E741 (the table below reads as a table)
ACTIVE = frozenset({Q, R})
STOPPED = frozenset({S, F, C, I})

# Why a run was interrupted: the ``cause`` of its "run_finished" event. Only the scheduler's
# loss is healed by the supervisor (``auto_resume``); a server's shutdown (its embedded
# cluster stops with it) or a worker closed with its scheduler still there is the user's.
Cause = Literal["scheduler_lost", "server_stopped", "worker_closed"]
SCHEDULER_LOST: Cause = "scheduler_lost"
SERVER_STOPPED: Cause = "server_stopped"
WORKER_CLOSED: Cause = "worker_closed"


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
    "auto_resume": Transition(
        frozenset({I}),
        Q,
        "the supervisor: a run the scheduler's loss interrupted, once a scheduler answers "
        "again (at most `HIERCTL_AUTO_RESUMES` times)",
    ),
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
        n = rowcount(session, delete_rows(RunRow).where(*guards))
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


# -- the named operations: every call site takes one of these, none composes its own guards --


@dataclass(frozen=True)
class Holder:
    """Who takes a run's lease: a fresh claim token, its Dask worker (its address, None
    outside Dask) and its process."""

    claim: str
    worker: str | None
    pid: int


def _lease_until(lease_s: float) -> datetime:
    return utcnow() + timedelta(seconds=lease_s)


def _held_by(holder: Holder, attempt: int, lease_s: float) -> dict[str, Any]:
    """The columns of a run held by ``holder``, on its ``attempt``-th claim since queued."""
    return {
        "claim": holder.claim,
        "worker": holder.worker,
        "worker_pid": holder.pid,
        "attempt": attempt + 1,
        "day_started_at": utcnow(),
        "error": None,
        "finished_at": None,
        "lease_expires_at": _lease_until(lease_s),
    }


def create_queued(session: Session, run: RunRow) -> RunRow:
    """Store the new run ``run`` as ``queued`` (generation 0, no claim yet) with its
    "queued" event: the machine's one way in. The row gets its id (flushed)."""
    run.status, run.generation, run.attempt = Q.value, 0, 0
    session.add(run)
    session.flush()
    session.add(EventRow(run_id=run.id, kind="queued", day=None, data={"status": Q.value}))
    return run


def acquire(
    session: Session,
    run_id: int,
    holder: Holder,
    *,
    generation: int,
    attempt: int,
    lease_s: float,
) -> bool:
    """``claim``: the queued run, as queued for the task of (``generation``, ``attempt``),
    becomes ``running`` under ``holder`` with a lease of ``lease_s``; False if it is not
    (any more) queued so."""
    values = {**_held_by(holder, attempt, lease_s), "started_at": utcnow()}
    where = {"generation": generation, "attempt": attempt}
    return transition(session, run_id, "claim", where=where, values=values)


def take_over(
    session: Session,
    run_id: int,
    holder: Holder,
    *,
    expired_claim: str,
    generation: int,
    attempt: int,
    lease_s: float,
) -> bool:
    """``take_over``: the run held under ``expired_claim`` (its lease expired: that worker is
    taken for lost), as seen at (``generation``, ``attempt``), passes to ``holder``."""
    where = {"generation": generation, "attempt": attempt}
    values = _held_by(holder, attempt, lease_s)
    return transition(
        session,
        run_id,
        "take_over",
        claim=expired_claim,
        expired=True,
        where=where,
        values=values,
    )


def renew(session: Session, run_id: int, claim: str, lease_s: float, **values: Any) -> bool:
    """Extend the lease of the run held under ``claim`` (``running``) by ``lease_s`` from
    now, setting ``values`` with it; False if the run is no longer held so (taken over,
    interrupted, failed, deleted). No status changes: not a transition."""
    stmt = (
        update(RunRow)
        .where(RunRow.id == run_id, RunRow.claim == claim, RunRow.status == R.value)
        .values(lease_expires_at=_lease_until(lease_s), **values)
    )
    return bool(rowcount(session, stmt))


Finish = Literal["succeed", "fail", "stop_cancelled", "interrupt"]


def finish(
    session: Session,
    run_id: int,
    claim: str,
    action: Finish,
    *,
    error: str | None = None,
    reported: str | None = None,
    cause: Cause | None = None,
) -> bool:
    """End the run still held under ``claim``: ``succeed``, ``fail``, ``stop_cancelled`` or
    ``interrupt``, with ``error`` as the run's error if given. A failure's event carries
    ``reported`` (default: the error); an interrupt's its ``cause``."""
    values = {} if error is None else {"error": error}
    shown = reported or error
    event: dict[str, Any] = {"error": shown} if action == "fail" and shown else {}
    if cause is not None:
        event["cause"] = cause
    return transition(session, run_id, action, claim=claim, values=values, event=event)


def expire(
    session: Session,
    run_id: int,
    claim: str,
    action: Literal["fail", "interrupt"],
    *,
    error: str,
    generation: int | None = None,
    attempt: int | None = None,
    cause: Cause | None = None,
) -> bool:
    """End the run whose lease under ``claim`` expired (its worker lost and nobody to take
    it over, or lost too often): ``fail`` or ``interrupt`` with ``error`` (and the event's
    ``cause``); if given, only as seen at (``generation``, ``attempt``)."""
    where = {k: v for k, v in (("generation", generation), ("attempt", attempt)) if v is not None}
    event = None if cause is None else {"cause": cause}
    return transition(
        session, run_id, action, claim=claim, expired=True, where=where,
        values={"error": error}, event=event,
    )  # fmt: skip


def fail_queued(
    session: Session, run_id: int, *, generation: int, attempt: int, error: str
) -> bool:
    """``fail`` the run still queued as (``generation``, ``attempt``): its task could not
    start."""
    where = {"generation": generation, "attempt": attempt, "status": Q.value}
    return transition(session, run_id, "fail", where=where, values={"error": error})


def interrupt(session: Session, run_id: int, error: str, cause: Cause = SERVER_STOPPED) -> bool:
    """``interrupt`` the active run whoever holds it: an embedded cluster's shutdown."""
    return transition(session, run_id, "interrupt", values={"error": error}, event={"cause": cause})


def scheduler_loss_resumes(session: Session, run_id: int) -> int | None:
    """For a run whose last stop was an interrupt caused by the scheduler's loss: how many
    times it was resumed automatically since the API last queued it (created, resumed,
    extended); None if its last stop was anything else (a cancel, a failure, a server's
    shutdown, a closed worker, an interrupt recorded before causes were)."""
    rows = session.execute(
        select(EventRow.kind, EventRow.data)
        .where(EventRow.run_id == run_id, EventRow.kind.in_(("queued", "run_finished")))
        .order_by(EventRow.id.desc())
    ).all()
    if not rows or rows[0].kind != "run_finished":
        return None
    last = rows[0].data or {}
    if last.get("status") != I.value or last.get("cause") != SCHEDULER_LOST:
        return None
    resumes = 0
    for kind, data in rows[1:]:
        if kind == "queued":
            if (data or {}).get("action") != "auto_resume":
                break  # the API's queueing: the count starts there
            resumes += 1
    return resumes


def auto_resume(session: Session, run_id: int, *, generation: int, resumes: int) -> bool:
    """``auto_resume``: the run interrupted by the scheduler's loss, as seen at
    ``generation`` and with no cancel pending (a user's cancel wins), is queued again as a
    new generation (attempt 0, no error), its event recording that this is automatic resume
    number ``resumes``. The caller bounds ``resumes`` (``scheduler_loss_resumes``)."""
    values = {"error": None, "generation": RunRow.generation + 1, "attempt": 0}
    where = {"generation": generation, "cancel_requested": False}
    event = {"cause": SCHEDULER_LOST, "resumes": resumes}
    return transition(session, run_id, "auto_resume", where=where, values=values, event=event)


def requeue(
    session: Session,
    run_id: int,
    action: Literal["resume", "extend"],
    *,
    last_day: int,
    changes: dict[str, Any] | None = None,
) -> None:
    """``resume`` or ``extend``: the stopped run, as read with ``last_day``, is queued again
    as a new generation of tasks (attempt 0, no cancel, no error), with ``changes`` (an
    extension's new ``last_day`` and config); a 409 if it does not apply (an extension read
    before another one committed included)."""
    values = {
        "cancel_requested": False,
        "error": None,
        "generation": RunRow.generation + 1,
        "attempt": 0,
        **(changes or {}),
    }
    where = {"last_day": last_day}
    transition(
        session, run_id, action, values=values, where=where, event={"action": action}, strict=True
    )


def delete(session: Session, run_id: int) -> None:
    """``delete`` the stopped run and its history; 409 while it is active, 404 if gone."""
    transition(session, run_id, "delete", strict=True)
