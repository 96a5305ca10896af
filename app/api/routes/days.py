"""/runs/{id}/days and /days/{day}/plans: the per-day table, π1 and every re-plan."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from sqlalchemy import select
from sqlalchemy.orm import Session, defer, selectinload

from app import runs as ops
from app.api.deps import PathInt, get_db
from app.db.models import DayRow, PlanRow, VehicleDayRow
from app.errors import NotFound
from app.schemas.days import DayPlans, DaySummary, PlanOut, VehiclePlans, VehicleSummary

router = APIRouter(prefix="/runs", tags=["days"])
Db = Annotated[Session, Depends(get_db)]


@router.get("/{run_id}/days", response_model=list[DaySummary], summary="Per-day summary")
def list_days(run_id: PathInt, db: Db) -> list[DaySummary]:
    """One row per stored day: served and planned per vehicle, min SOC, failures, re-plans."""
    ops.get_run(db, run_id)
    days = db.scalars(select(DayRow).where(DayRow.run_id == run_id).order_by(DayRow.day))
    vds: dict[int, list[VehicleDayRow]] = {}
    for v in db.scalars(
        select(VehicleDayRow)
        .where(VehicleDayRow.run_id == run_id)
        .options(defer(VehicleDayRow.visits), defer(VehicleDayRow.divergences))  # not served
        .order_by(VehicleDayRow.day, VehicleDayRow.vehicle)
    ):
        vds.setdefault(v.day, []).append(v)
    replans: dict[tuple[int, int], int] = {}
    for day, vehicle, seq in db.execute(
        select(PlanRow.day, PlanRow.vehicle, PlanRow.seq).where(PlanRow.run_id == run_id)
    ):
        replans[(day, vehicle)] = max(replans.get((day, vehicle), 0), seq)
    out = []
    for d in days:
        vehicles = [
            VehicleSummary.model_validate(v).model_copy(
                update={"replans": replans.get((d.day, v.vehicle), 0)}
            )
            for v in vds.get(d.day, [])
        ]
        out.append(DaySummary.model_validate(d).model_copy(update={"vehicles": vehicles}))
    return out


@router.get("/{run_id}/days/{day}/plans", response_model=DayPlans, summary="Plans of a day")
def day_plans(run_id: PathInt, day: PathInt, db: Db) -> DayPlans:
    """π1 of each vehicle at the day start (seq 0), then each re-plan with its cause."""
    ops.get_run(db, run_id)
    vds = list(
        db.scalars(
            select(VehicleDayRow)
            .where(VehicleDayRow.run_id == run_id, VehicleDayRow.day == day)
            .order_by(VehicleDayRow.vehicle)
        )
    )
    if not vds:
        raise NotFound(f"run {run_id} has no stored day {day}")
    plans = db.scalars(
        select(PlanRow)
        .where(PlanRow.run_id == run_id, PlanRow.day == day)
        .options(selectinload(PlanRow.stops))
        .order_by(PlanRow.vehicle, PlanRow.seq)
    )
    by_vehicle: dict[int, list[PlanOut]] = {}
    for p in plans:
        by_vehicle.setdefault(p.vehicle, []).append(PlanOut.model_validate(p))
    return DayPlans(
        day=day,
        vehicles=[
            VehiclePlans(
                vehicle=v.vehicle,
                plans=by_vehicle.get(v.vehicle, []),
                visits=v.visits,
                divergences=v.divergences,
            )
            for v in vds
        ],
    )
