"""Wire schemas of studies: the POST body (also the CLI's spec), the study resource."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from app.db.models import DB_INT_MAX
from app.schemas.runs import UTCTimestamp
from app.seeds import parse_seeds
from planners.settings import check_confidence

ReplanMode = Literal["never", "on_divergence"]
REPLAN_ORDER = ("never", "on_divergence")
StudyStatus = Literal["running", "succeeded", "failed", "cancelled", "interrupted"]


class StudyCreate(BaseModel):
    """A grid of runs: every (seed, P_E, replan) on the preset's world, per population."""

    model_config = ConfigDict(extra="forbid")

    preset: str = Field("paper", description="Named preset (GET /presets).")
    seeds: list[int] = Field(
        ..., min_length=1, description="Worlds: a list of seeds or a string like '0-49' or '0-4,9'."
    )
    p_e: list[float] = Field([0.5, 0.95], description="Confidences P_E of eq. (pe).")
    replan: list[ReplanMode] = Field(["never", "on_divergence"], description="Re-plan modes.")
    days: int | None = Field(None, ge=1, description="Days per run (default: the preset's).")
    config: dict[str, Any] = Field(
        default_factory=dict, description="Overrides of any run-config field, as for a run."
    )
    conditioned: bool = Field(
        False,
        description="Also run the conditioned population: the same seeds with "
        "world.resample_unreachable (worlds redrawn until every customer is reachable under "
        "the priors). Worlds that needed no redraw share their runs with the 'all' population.",
    )
    max_fail_rate: float | None = Field(
        None,
        gt=0,
        lt=1,
        description="Risk threshold: the study recommends the P_E serving the most customers "
        "whose failed vehicle-day rate's upper 95 % bound stays at or under it.",
    )

    @field_validator("seeds", mode="before")
    @classmethod
    def _seeds(cls, value: Any) -> Any:
        if isinstance(value, str):
            return parse_seeds(value)  # ValueError → 422 naming "seeds"
        return value

    @field_validator("seeds")
    @classmethod
    def _seeds_sorted(cls, value: list[int]) -> list[int]:
        if not value:
            raise ValueError("give at least one seed")
        if any(s < 0 or s > DB_INT_MAX for s in value):
            raise ValueError(f"seeds are integers in [0, {DB_INT_MAX}]")
        return sorted(set(value))

    @field_validator("p_e")
    @classmethod
    def _p_e(cls, value: list[float]) -> list[float]:
        if not value:
            raise ValueError("give at least one P_E")
        for p in value:
            check_confidence(p)  # one message for the whole list, located at p_e
        return sorted(set(value))

    @field_validator("replan")
    @classmethod
    def _replan(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("give at least one re-plan mode")
        return [m for m in REPLAN_ORDER if m in value]

    def populations(self) -> list[str]:
        return ["all", "conditioned"] if self.conditioned else ["all"]

    def n_cells(self) -> int:
        return len(self.seeds) * len(self.p_e) * len(self.replan) * len(self.populations())


class StudyProgress(BaseModel):
    runs_total: int = Field(description="Distinct runs (a world shared by both populations once).")
    runs_done: int = Field(description="Runs that stopped: succeeded, failed, cancelled or ...")
    runs_succeeded: int
    runs_failed: int = Field(description="Runs that failed (an error, a day timeout).")
    runs_active: int
    days_done: int
    days_total: int
    failed_vehicle_days: int = Field(description="Vehicle-days failed so far in its runs.")
    fraction: float


class StudyCell(BaseModel):
    population: str
    seed: int
    p_e: float
    replan: str
    run_id: int
    status: str
    days_done: int


class StudyOut(BaseModel):
    id: int
    status: StudyStatus
    spec: dict[str, Any]
    progress: StudyProgress
    created_at: UTCTimestamp
    stats: dict[str, Any] | None = Field(
        None,
        description="The statistics (sim.study.analyse) over the cells whose run succeeded "
        "so far ('cells_analysed'; a run shared by both populations fills two cells); "
        "'complete': every cell's run has.",
    )


class StudyPage(BaseModel):
    items: list[StudyOut]
    total: int
    limit: int
    offset: int
