"""/findings: the paper's findings (Sec. VI) checked on stored runs of one world."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Query
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app import runs as ops
from app.api.deps import get_db
from app.db.models import DB_INT_MAX, DayRow, RunRow, VehicleDayRow
from app.errors import InvalidInput
from app.schemas.findings import FindingsOut
from sim.findings import CHECKS, RunOutline, paper_findings

router = APIRouter(tags=["findings"])
Db = Annotated[Session, Depends(get_db)]

# role: (P_E, re-planning mode) the run in that role must have
ROLES = {"pe095": (0.95, "never"), "pe05": (0.5, "never"), "on_divergence": (0.5, "on_divergence")}


def _outline(db: Session, run: RunRow, days: int) -> RunOutline:
    """The run's first ``days`` stored days, as the checks read them."""
    rows = list(
        db.scalars(
            select(DayRow).where(DayRow.run_id == run.id, DayRow.day <= days).order_by(DayRow.day)
        )
    )
    day1 = db.scalars(
        select(VehicleDayRow.customers_planned)
        .where(VehicleDayRow.run_id == run.id, VehicleDayRow.day == 1)
        .order_by(VehicleDayRow.vehicle)
    )
    return RunOutline(
        [d.customers_planned for d in rows],
        list(day1),
        [d.stranded for d in rows],
        [d.failures for d in rows],
    )


def _days_stored(db: Session, run: RunRow) -> int:
    return db.scalar(select(func.count()).where(DayRow.run_id == run.id)) or 0


@router.get("/findings", response_model=FindingsOut, summary="The paper's findings on runs")
def get_findings(
    db: Db,
    pe095: Annotated[
        int, Query(ge=0, le=DB_INT_MAX, description="Run id: P_E 0.95, planned once a day.")
    ],
    pe05: Annotated[
        int,
        Query(ge=0, le=DB_INT_MAX, description="Run id: P_E 0.5, planned once a day, same world."),
    ],
    on_divergence: Annotated[
        int | None,
        Query(ge=0, le=DB_INT_MAX, description="Run id: P_E 0.5 with on_divergence, same world."),
    ] = None,
) -> FindingsOut:
    """The checks of the paper's findings (day-1 count, rise, safety, faster rise, failure
    within two weeks, and with an on_divergence run fewer failures) on runs of one world,
    over the days all of them have stored so far (a running run gives partial findings)."""
    ids = {"pe095": pe095, "pe05": pe05, "on_divergence": on_divergence}
    runs = {role: ops.get_run(db, i) for role, i in ids.items() if i is not None}
    world = runs["pe095"].world_id
    for role, run in runs.items():
        p_e, replan = ROLES[role]
        if (run.p_e, run.replan) != (p_e, replan):
            raise InvalidInput(
                f"run {run.id} has P_E {run.p_e:g}, replan {run.replan}; this role needs "
                f"P_E {p_e:g}, replan {replan}",
                field=role,
            )
        if run.world_id != world:
            raise InvalidInput(
                f"run {run.id} is on world {run.world_id}, run {pe095} (pe095) on world "
                f"{world}: the findings compare runs of one world",
                field=role,
            )
        if run.first_day != 1:
            raise InvalidInput(
                f"run {run.id} starts on day {run.first_day} (it continues another run's "
                "learning); the findings read a run from day 1",
                field=role,
            )
    stored = {role: _days_stored(db, run) for role, run in runs.items()}
    for role, days in stored.items():
        if not days:
            raise InvalidInput(f"run {runs[role].id} has no stored day yet", field=role)
    n = min(stored.values())
    outlines = [_outline(db, runs[role], n) for role in ("pe095", "pe05", "on_divergence")
                if role in runs]  # fmt: skip
    f = paper_findings(*outlines)
    return FindingsOut(
        runs={role: run.id for role, run in runs.items()},
        world_id=world,
        days=n,
        passed=f.passed,
        measured=f.measured,
        checks=CHECKS,
    )
