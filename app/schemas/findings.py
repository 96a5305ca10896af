"""Wire schema of the paper's findings (sim.findings) on stored runs of one world."""

from __future__ import annotations

from pydantic import BaseModel, Field


class FindingsOut(BaseModel):
    """Per check of :mod:`sim.findings`: passed (null = the runs cannot decide it yet)."""

    runs: dict[str, int] = Field(description="The runs read, by role: pe095, pe05, on_divergence.")
    world_id: int
    days: int = Field(description="Days the checks read (the fewest any of the runs stored).")
    passed: dict[str, bool | None]
    measured: dict[str, str]
    checks: dict[str, str] = Field(description="What each check asks.")
