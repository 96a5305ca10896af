"""Validated configuration of Level 1 (pydantic at the edge; plain data inside)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, WithJsonSchema


def check_confidence(p_e: float) -> float:
    """The rule of P_E, eq. (pe)'s confidence, in its one home: strictly between 0 and 1
    (at 0 the bounds are the samples' range, at 1 they are infinite)."""
    if not (math.isfinite(p_e) and 0.0 < p_e < 1.0):
        raise ValueError(f"P_E must lie strictly between 0 and 1, got {p_e:g}")
    return p_e


# P_E as a field type: the config, the API's run and study schemas and Level 1 take it from
# here; its JSON Schema says the same range
Confidence = Annotated[
    float,
    AfterValidator(check_confidence),
    WithJsonSchema({"type": "number", "exclusiveMinimum": 0, "exclusiveMaximum": 1}),
]


class Level1Settings(BaseModel):
    """Knobs of SA1 and DM1. Problem facts (battery, rate, limit, reserve) live in ProblemData."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    p_e: Confidence = Field(
        0.95,
        description="Confidence P_E of eq. (pe); the paper's learning rate (0.95 or 0.5).",
    )
    directed: bool = Field(
        False,
        description="Learn R_ij and R_ji separately; by default a traversal of either "
        "direction is a sample of the same undirected edge.",
    )
    soc_threshold: float = Field(
        5.0,
        ge=0.0,
        description="Re-plan when the arrival SOC is below the plan's SOC_ref by more than "
        "this (SOC %).",
    )
    time_threshold: float = Field(
        30.0,
        ge=0.0,
        description="Re-plan when the arrival time is past the plan's k_ref by more than this (s).",
    )
    model_change_threshold: float = Field(
        0.2,
        ge=0.0,
        description="Re-plan when the upper bounds (time or energy) summed over the plan's "
        "remaining edges rose by more than this fraction since the plan was made (a fall "
        "makes the plan safer and triggers nothing).",
    )
    charge_policy: Literal["lazy", "eager"] = Field(
        "lazy",
        description="How the minimal total charge of a route is spread over its charger visits: "
        "'lazy' charges at each charger just enough to reach the next charger or the depot "
        "at the reserve; 'eager' charges as early as possible (up to full). Both charge the "
        "same total, the minimum the route needs.",
    )
    clustering_restarts: int = Field(
        3,
        ge=1,
        le=100,
        description="Number of clustering seeds (farthest-first rotations) tried by DM1; at "
        "most 100 (each restart is a k-medoids pass: unbounded, one plan could take hours).",
    )
    improvement_budget: int = Field(
        100_000,
        ge=0,
        le=100_000_000,  # ~10^3 times the default: a bound, so no setting plans for hours
        description="Work budget of DM1's relocate/swap improvement of the clustering: the "
        "labels its exact group re-solves may expand in total (Route.work; a re-solve of a "
        "group seen before is free). The improvement stops when a pass finds nothing better "
        "or the budget is spent. A count, not a wall-clock time, so plans are deterministic. "
        "The default costs ~0.15 s on the paper preset's day-1 plan and ~0.3 s on later "
        "days (docs/level1.md).",
    )
