"""Validated configuration of Level 1 (pydantic at the edge; plain data inside)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class Level1Settings(BaseModel):
    """Knobs of SA1 and DM1. Problem facts (battery, rate, limit, reserve) live in ProblemData."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    p_e: float = Field(
        0.95,
        gt=0.0,
        lt=1.0,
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
