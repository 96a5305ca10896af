"""What every world reader returns: the world's config (with its layout) and the warnings."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sim.world import WorldConfig

WorldFormat = Literal["toml", "json", "evrp", "evrptw"]
FORMATS: tuple[WorldFormat, ...] = ("toml", "json", "evrp", "evrptw")


@dataclass(frozen=True)
class WorldSource:
    """A world read from a file: a :class:`WorldConfig` with ``layout`` set.

    ``warnings`` name every field of the file the model drops (docs/world.md, *Importers*).
    """

    config: WorldConfig
    format: WorldFormat
    name: str
    description: str = ""
    warnings: tuple[str, ...] = ()
