"""Wire schemas of a run's world: nodes and the edges' true parameters."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel


class NodeOut(BaseModel):
    id: int
    kind: str
    x: float
    y: float


class EdgeTruth(BaseModel):
    """The plant's parameters of an edge (for analysis; the controllers never see them)."""

    i: int
    j: int
    distance: float
    alpha_min: float
    alpha_max: float
    v_max: float


class WorldOut(BaseModel):
    id: int
    seed: int
    config: dict[str, Any]
    nodes: list[NodeOut]
    edges: list[EdgeTruth]
