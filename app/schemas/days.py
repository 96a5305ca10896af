"""Wire schemas of days, plans and visits, read from the stored rows (``from_attributes``).

What they hold is :mod:`sim.results`' records as the store wrote them (``app.db.store``);
``tests/app/test_results_parity.py`` checks, field by field, that they serve what
results.json has.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

FROM_ROWS = ConfigDict(from_attributes=True)


class VehicleSummary(BaseModel):
    model_config = FROM_ROWS

    vehicle: int
    customers_planned: int
    customers_served: int
    min_soc_planned: float | None
    min_soc_actual: float | None
    stranded: bool
    late: bool
    returned: bool
    failed: bool
    replans: int = 0  # not a column: counted from the day's plans
    end_time: float


class DaySummary(BaseModel):
    """One row of the CLI's table: served per vehicle, min SOC planned/actual, failures."""

    model_config = FROM_ROWS

    day: int
    customers_planned: int
    customers_served: int
    failures: int
    stranded: int
    replans: int
    min_soc_planned: float | None
    min_soc_actual: float | None
    unserved: list[int]
    unservable: list[int]
    planning_s: float
    wall_s: float
    vehicles: list[VehicleSummary] = []


class StopOut(BaseModel):
    """One row of π1,i (``planners.signals.Stop``), on every route that serves plans."""

    model_config = FROM_ROWS

    node: int
    soc_ref: float
    k_ref: float
    charge_time: float


class PlanOut(BaseModel):
    """π1,i: ``seq`` 0 is the day-start plan, later ones re-plans with their cause."""

    model_config = FROM_ROWS

    seq: int
    time: float
    cause: str
    feasible: bool
    served: list[int]
    stops: list[StopOut]


class VisitOut(BaseModel):
    node: int
    planned_soc: float | None
    planned_time: float | None
    soc: float | None
    time: float
    charge_time: float


class VehiclePlans(BaseModel):
    vehicle: int
    plans: list[PlanOut]
    visits: list[VisitOut]
    divergences: list[str]


class DayPlans(BaseModel):
    day: int
    vehicles: list[VehiclePlans]
