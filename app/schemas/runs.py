"""Wire schemas of runs: the POST body, the run resource, pages, extension."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import AwareDatetime, BaseModel, ConfigDict, Field, PlainSerializer, WithJsonSchema

from app.db.models import DB_INT_MAX
from app.schemas.types import Count
from app.status import RunStatus
from planners.settings import Confidence


def _iso_utc(t: datetime) -> str:
    """ISO 8601 with the offset written out, ``+00:00`` (pydantic writes ``Z``), as the event
    stream's ``created_at`` has it."""
    return t.astimezone(UTC).isoformat()


# A stored instant (app.db.models.UTCDateTime gives aware UTC); a naive one is an error


UTCTimestamp = Annotated[
    AwareDatetime,
    PlainSerializer(_iso_utc, return_type=str, when_used="json"),
    # time-zone aware on the wire: always with its offset, which the pattern says
    WithJsonSchema({"type": "string", "format": "date-time", "pattern": r"(Z|[+-]\d{2}:\d{2})$"}),
]


class RunCreate(BaseModel):
    """A new run: a preset, top-level choices, and ``config`` for any other override."""

    # strict: "days": true is no count (it was read as 1); "" no preset name (it was the default)
    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        json_schema_extra={"examples": [{"preset": "small", "seed": 1, "days": 1}]},
    )

    preset: str | None = Field(
        None,
        min_length=1,
        description="Named preset (GET /presets); default 'paper', or the source run's.",
    )
    seed: Count | None = Field(
        None, ge=0, le=DB_INT_MAX, description="Seed of the world and the daily α."
    )
    days: Count | None = Field(None, ge=1, description="Days to simulate (capped by the server).")
    p_e: Confidence | None = Field(None, description="Confidence P_E of eq. (pe).")
    replan: Literal["never", "on_divergence"] | None = Field(None, description="Re-plan mode.")
    continue_from: Count | None = Field(
        None,
        ge=1,
        le=DB_INT_MAX,
        description="Start from the learning history of this earlier run on the same world; "
        "the days continue its numbering.",
    )
    world_id: int | None = Field(
        None,
        ge=1,
        le=DB_INT_MAX,
        description="Run on this stored world (POST /worlds, GET /worlds) instead of a "
        "preset's; the other settings are the paper preset's and the overrides below.",
    )
    config: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides of any run-config field (the engine's RunConfig): world, "
        "level0, level1, focus_edge, record_traces, and days, p_e, seed, replan, where the "
        "top-level fields win.",
    )


class RunExtend(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    days: Count = Field(..., ge=1, description="Days to add after the run's last day.")


class Progress(BaseModel):
    days_done: int
    days_total: int
    first_day: int
    last_day: int
    last_day_done: int | None = Field(None, description="The latest stored day.")
    fraction: float


class RunOut(BaseModel):
    id: int
    status: RunStatus
    preset: str
    seed: int
    p_e: float
    replan: str
    world_id: int
    continue_from: int | None
    progress: Progress
    failed_vehicle_days: int = Field(
        0,
        description="Vehicle-days of the stored days that failed (out of charge, late, not back).",
    )
    lowest_soc: float | None = Field(
        None, description="The lowest actual SOC [%] of any stored day (null: no day yet)."
    )
    cancel_requested: bool
    error: str | None
    config: dict[str, Any]
    created_at: UTCTimestamp
    started_at: UTCTimestamp | None
    finished_at: UTCTimestamp | None


class RunPage(BaseModel):
    items: list[RunOut]
    total: int
    limit: int
    offset: int
