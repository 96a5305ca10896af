"""Wire schemas of stored worlds: the upload (a world file's text) and the world resource."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictStr

from app.schemas.runs import UTCTimestamp
from app.schemas.world import NodeOut

MAX_WORLD_TEXT = 1_000_000  # characters: a 221-node world file is ~20 kB


class WorldUpload(BaseModel):
    """A world file's content: a TOML/JSON world file, a CEC-12 .evrp or an E-VRPTW text."""

    model_config = ConfigDict(extra="forbid", strict=True)

    text: StrictStr = Field(
        ..., min_length=1, max_length=MAX_WORLD_TEXT, description="The file's content as text."
    )
    format: Literal["toml", "json", "evrp", "evrptw"] | None = Field(
        None, description="The file's format; left out: detected from the content."
    )
    name: StrictStr | None = Field(
        None, min_length=1, max_length=200, description="Name to store (default: the file's)."
    )


class WorldSummary(BaseModel):
    """A stored world: uploaded (``seed`` null) or generated for a run (config + seed)."""

    id: int
    source: Literal["generated", "toml", "json", "evrp", "evrptw"] = Field(
        description="'generated' (from a config and a seed), or the uploaded file's format."
    )
    name: str | None
    description: str | None
    seed: int | None = Field(
        description="The seed of a generated world; null for an uploaded one (each run "
        "draws the edges the file leaves out with its own seed)."
    )
    n_nodes: int
    n_customers: int
    n_chargers: int
    n_vehicles: int
    warnings: list[str] = Field(description="Fields of the file the import dropped.")
    created_at: UTCTimestamp


class WorldDetail(WorldSummary):
    config: dict[str, Any] = Field(description="The world's WorldConfig, with its layout.")
    nodes: list[NodeOut] = Field(description="Nodes in engine order (0: the depot).")
    labels: list[str] = Field(description="The file's id of every node, in engine order.")


class WorldPage(BaseModel):
    items: list[WorldSummary]
    total: int
    limit: int
    offset: int
