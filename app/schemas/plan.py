"""Wire schemas of POST /plan: Level 1 alone on a graph the caller gives."""

from __future__ import annotations

import json
from typing import Any, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.schemas.days import StopOut
from app.schemas.types import Count

# Strict at the edge: true is no count, "3" no number, Infinity no time (a 422 each)
STRICT = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)
# Faster charging is no battery: from 1e8 %/s a charge takes under the 1e-6 s the route
# evaluator resolves, so DM1 refused its own plans (a 503 after the planner ran)
MAX_CHARGE_RATE = 1000.0


class PlanNode(BaseModel):
    model_config = STRICT

    kind: Literal["depot", "customer", "charger"]


class PlanEdge(BaseModel):
    """Weights of edge (i, j): T̂ and Ê directly, or bounds (the upper ones are planned with)."""

    model_config = STRICT

    i: Count = Field(..., ge=0)
    j: Count = Field(..., ge=0)
    time: float | None = Field(None, ge=0, description="T̂_ij [s].")
    energy: float | None = Field(None, ge=0, description="Ê_ij [SOC %].")
    time_lo: float | None = Field(None, ge=0)
    time_hi: float | None = Field(None, ge=0)
    energy_lo: float | None = Field(None, ge=0)
    energy_hi: float | None = Field(None, ge=0)

    @model_validator(mode="after")
    def _weights(self) -> Self:
        t = self.time if self.time is not None else self.time_hi
        e = self.energy if self.energy is not None else self.energy_hi
        if t is None or e is None:
            raise ValueError("give time and energy (T̂, Ê) or time_hi and energy_hi")
        for name, lo, hi in (("time", self.time_lo, t), ("energy", self.energy_lo, e)):
            if lo is not None and lo > hi:
                raise ValueError(f"{name}_lo ({lo}) must not exceed the upper bound ({hi})")
        return self

    def weights(self) -> tuple[float, float]:
        t = self.time if self.time is not None else self.time_hi
        e = self.energy if self.energy is not None else self.energy_hi
        assert t is not None and e is not None
        return float(t), float(e)


class PlanRequest(BaseModel):
    model_config = STRICT

    nodes: list[PlanNode] = Field(
        ..., min_length=2, description="Node kinds (a node's id is its index); one depot."
    )
    edges: list[PlanEdge] = Field(
        ...,
        description="Every pair of nodes once (undirected by default), i and j ids of two "
        "different nodes.",
    )
    directed: bool = Field(False, description="Edges are directed: give both (i, j) and (j, i).")
    fleet_size: Count = Field(2, ge=1)
    time_limit: float = Field(..., gt=0, description="Daily time limit [s].")
    battery: float = Field(100.0, gt=0, description="Battery capacity [SOC %].")
    reserve: float = Field(0.0, ge=0, description="SOC kept at every node; below battery.")
    charge_rate: float = Field(
        3.0, gt=0, le=MAX_CHARGE_RATE, description="Charging rate [SOC %/s]."
    )
    settings: dict[str, Any] = Field(
        default_factory=dict, description="Overrides of the Level 1 settings (DM1's knobs)."
    )

    def settings_json(self) -> str:
        """The settings overrides as JSON: validated in strict JSON mode at the edge."""
        return json.dumps(self.settings)


class PlannedVehicle(BaseModel):
    """π1,i as DM1 returned it (``planners.signals.VehiclePlan``, read by attribute)."""

    model_config = ConfigDict(from_attributes=True)

    vehicle: int
    stops: list[StopOut]
    served: list[int]
    feasible: bool
    tour_time: float
    min_soc: float


class PlanResponse(BaseModel):
    """π1 for the fleet, and what could not be served."""

    plans: list[PlannedVehicle]
    unserved: list[int]
    unservable: list[int]
    n_served: int
    total_time: float
    solve_s: float
    optimal: bool = Field(
        description="Every route is the exact optimum of its vehicle's group: neither a route "
        "search nor DM1's improvement of the groups stopped at the server's work budget "
        "(DM1's clustering is a heuristic either way)."
    )
    bound: Literal["labels", "seconds"] | None = Field(
        description="The first work bound the plan reached (plan_work_labels per route "
        "search, plan_work_s per plan: past it every search and the improvement stop at "
        "their best so far); null when optimal."
    )
