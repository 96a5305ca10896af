"""An explicit layout: the nodes of a world and optional per-edge plant parameters.

A :class:`Layout` replaces the uniform draw of node positions (``WorldConfig.layout``):
nodes keep the ids their file gives them, and the engine numbers them depot first, then
the customers, then the chargers, each in file order (``Layout.ordered``). Edges not listed
take α ranges and speed limits drawn from the world's ranges with the run's seed, as in a
generated world (docs/world.md, *World files*).
"""

from __future__ import annotations

from typing import Annotated, Literal, Self

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, StrictInt, model_validator

NodeId = Annotated[str, Field(min_length=1, max_length=64)] | StrictInt
Coordinate = StrictFloat  # an integer is a float too; a string or a boolean is not
PositiveNumber = Annotated[StrictFloat, Field(gt=0)]
MAX_LAYOUT_NODES = 1 + 200 + 20  # WorldConfig's caps: 200 customers, 20 chargers


class LayoutNode(BaseModel):
    """One node: its id in the file, its role and its position [m]."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    id: NodeId = Field(description="The node's name in the file (a string or an integer).")
    kind: Literal["depot", "customer", "charger"] = Field(description="Role (Sec. III).")
    x: Coordinate = Field(description="East coordinate [m].")
    y: Coordinate = Field(description="North coordinate [m].")


class LayoutEdge(BaseModel):
    """Plant parameters of one undirected edge; what is left out is drawn (eq. alpha)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    i: NodeId = Field(description="Id of one end.")
    j: NodeId = Field(description="Id of the other end.")
    alpha_min: PositiveNumber | None = Field(
        None, description="α_min,ij (with alpha_max, both or neither)."
    )
    alpha_max: PositiveNumber | None = Field(None, description="α_max,ij.")
    v_max: PositiveNumber | None = Field(None, description="Speed limit V_max,ij [m/s].")

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.i == self.j:
            raise ValueError(f"an edge joins two different nodes, got {self.i!r} twice")
        if (self.alpha_min is None) != (self.alpha_max is None):
            raise ValueError("give alpha_min and alpha_max together (or neither: both drawn)")
        if self.alpha_min is not None and self.alpha_min >= self.alpha_max:  # type: ignore[operator]
            raise ValueError(
                f"alpha_min ({self.alpha_min}) must be below alpha_max ({self.alpha_max})"
            )
        return self


class Layout(BaseModel):
    """Nodes (exactly one depot, at least one customer) and per-edge overrides."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    nodes: list[LayoutNode] = Field(min_length=2, max_length=MAX_LAYOUT_NODES)
    edges: list[LayoutEdge] = Field(default_factory=list)

    @model_validator(mode="after")
    def _check(self) -> Self:
        # messages start with the path of the item at fault: "nodes.3: ..." (sim.worlds)
        seen: set[str] = set()
        for k, node in enumerate(self.nodes):
            if str(node.id) in seen:
                raise ValueError(f"nodes.{k}.id: node id {node.id!r} is listed twice")
            seen.add(str(node.id))
        depots = [n.id for n in self.nodes if n.kind == "depot"]
        if len(depots) != 1:
            raise ValueError(f"nodes: need exactly one depot, got {len(depots)}")
        if not any(n.kind == "customer" for n in self.nodes):
            raise ValueError("nodes: need at least one customer")
        pairs: set[frozenset[str]] = set()
        for k, edge in enumerate(self.edges):
            for end in ("i", "j"):
                if str(getattr(edge, end)) not in seen:
                    raise ValueError(f"edges.{k}.{end}: no node {getattr(edge, end)!r}")
            pair = frozenset((str(edge.i), str(edge.j)))
            if pair in pairs:
                raise ValueError(f"edges.{k}: edge ({edge.i!r}, {edge.j!r}) is listed twice")
            pairs.add(pair)
        return self

    def ordered(self) -> list[LayoutNode]:
        """The nodes in engine order: the depot (node 0), customers, chargers."""
        rank = {"depot": 0, "customer": 1, "charger": 2}
        return sorted(self.nodes, key=lambda n: rank[n.kind])  # stable: file order kept

    def extent(self) -> float:
        """Side of the square [0, side]² from the origin that holds every node [m], at
        least 10 m: the ``grid_size`` of a layout world, for displays that draw the grid."""
        return max(10.0, *(max(n.x, n.y) for n in self.nodes))

    def count(self, kind: str) -> int:
        return sum(1 for n in self.nodes if n.kind == kind)

    def index(self) -> dict[str, int]:
        """Engine node number of every file id (as a string)."""
        return {str(n.id): k for k, n in enumerate(self.ordered())}
