"""Wire schemas of days, plans and visits, read from the stored rows (``from_attributes``).

Their fields are :mod:`sim.results`' records' (``app/schemas/records.py``), as the store
wrote them (``app/db/store.py``); ``tests/app/test_results_parity.py`` checks, field by field,
that they serve what results.json has.
"""

from __future__ import annotations

from pydantic import BaseModel

from app.schemas.records import FROM_ROWS, from_records
from planners.signals import Stop
from sim.results import DayResult, PlanRecord, VehicleDay, Visit

# a vehicle's plans, visits and divergences are served at /plans, its traversals and trace at
# /trace
SERVED_ELSEWHERE = ("plans", "visits", "divergences", "traversals", "trace")


@from_records(VehicleDay, exclude=SERVED_ELSEWHERE)
class VehicleSummary(BaseModel):
    model_config = FROM_ROWS

    replans: int = 0  # not a column: counted from the day's plans


@from_records(DayResult, exclude=("vehicles",))
class DaySummary(BaseModel):
    """One row of the CLI's table: served per vehicle, min SOC planned/actual, failures."""

    model_config = FROM_ROWS

    wall_s: float
    vehicles: list[VehicleSummary] = []


@from_records(Stop)
class StopOut(BaseModel):
    """One row of π1,i (``planners.signals.Stop``), on every route that serves plans."""

    model_config = FROM_ROWS


@from_records(PlanRecord, computed=False)  # by stop, not results.json's columns
class PlanOut(BaseModel):
    """π1,i: ``seq`` 0 is the day-start plan, later ones re-plans with their cause."""

    model_config = FROM_ROWS

    seq: int
    stops: list[StopOut]


@from_records(Visit)
class VisitOut(BaseModel):
    pass


class VehiclePlans(BaseModel):
    vehicle: int
    plans: list[PlanOut]
    visits: list[VisitOut]
    divergences: list[str]


class DayPlans(BaseModel):
    day: int
    vehicles: list[VehiclePlans]
