"""Validated configuration of one engine run (pydantic at the edge, plain data inside).

A :class:`RunConfig` names the world (overrides of :class:`sim.world.WorldConfig`), the
number of days, the learning rate P_E of eq. (pe), the seed, the re-planning mode and the
Level 0 / Level 1 settings. It can be loaded from a JSON or TOML file; unknown keys and bad
values are errors naming the field.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, Self

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    ValidationError,
    ValidationInfo,
    field_validator,
    model_validator,
)

from controllers.settings import Level0Settings
from planners.settings import Confidence, Level1Settings
from sim.config_file import read_config_file
from sim.world import WorldConfig

ReplanMode = Literal["never", "on_divergence"]


class RunConfig(BaseModel):
    """One run: world, days, P_E, seed, re-planning mode, Level 0 and Level 1 settings."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    world: WorldConfig = Field(default_factory=WorldConfig, description="The example world.")
    days: int = Field(20, ge=1, le=1000, description="Days (iterations) to simulate.")
    p_e: Confidence = Field(0.95, description="Confidence P_E of eq. (pe), the learning rate.")
    seed: int = Field(0, ge=0, description="Seed of the world and of the daily α draws.")
    replan: ReplanMode = Field(
        "never",
        description="'never': plan once a day (the paper); 'on_divergence': re-plan a vehicle "
        "at a node arrival when SA1 reports a divergence.",
    )
    level0: Level0Settings = Field(
        default_factory=Level0Settings, description="Level 0 (SA0/DM0) settings."
    )
    level1: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides of Level 1 (SA1/DM1) settings except p_e, which is set above.",
    )
    focus_edge: tuple[int, int] = Field(
        None,  # resolved by _default_focus_edge
        validate_default=True,
        description="Directed edge (i, j) of the Fig. 5 plot of planned vs executed; unset "
        "(or None): (0, n_customers), from the depot to the last customer, (0, 20) in the "
        "paper's world. Unset, it follows world overrides (with_overrides).",
    )
    record_traces: bool = Field(
        True, description="Keep the full per-step traces (t, z, y, θ, v, soc, a, δ, edge)."
    )

    @model_validator(mode="before")
    @classmethod
    def _none_is_unset(cls, data: Any) -> Any:
        """focus_edge None = not set (the default follows the world)."""
        if isinstance(data, dict) and "focus_edge" in data and data["focus_edge"] is None:
            data = {k: v for k, v in data.items() if k != "focus_edge"}
        return data

    @field_validator("focus_edge", mode="before")
    @classmethod
    def _default_focus_edge(cls, value: Any, info: ValidationInfo) -> Any:
        world = info.data.get("world")
        if value is None and isinstance(world, WorldConfig):
            return (0, world.n_customers)  # the depot and the last customer
        return value

    @model_validator(mode="after")
    def _check(self) -> Self:
        if "p_e" in self.level1:
            raise ValueError("level1.p_e: set the learning rate with the top-level field p_e")
        try:
            Level1Settings(**self.level1)
        except ValidationError as e:
            err = e.errors()[0]
            loc = ".".join(str(p) for p in err["loc"])
            raise ValueError(f"level1.{loc}: {err['msg']}") from None
        n = 1 + self.world.n_customers + self.world.n_chargers
        i, j = self.focus_edge
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"focus_edge: ({i}, {j}) is not an edge of the {n}-node world")
        return self

    def level1_settings(self) -> Level1Settings:
        return Level1Settings(p_e=self.p_e, **self.level1)

    def with_overrides(self, **changes: Any) -> RunConfig:
        """A validated copy with top-level fields replaced; ``world`` is a dict of overrides.

        An unset ``focus_edge`` stays unset, so it follows the (new) world.
        """
        data = self.model_dump(exclude=None if "focus_edge" in self.model_fields_set
                               else {"focus_edge"})  # fmt: skip
        world = changes.pop("world", None)
        if isinstance(world, BaseModel):
            world = world.model_dump()
        if world is not None:
            if not isinstance(world, Mapping):
                raise ValueError(
                    f"world: must be a table/object of WorldConfig fields, got "
                    f"{type(world).__name__} {world!r}"
                )
            data["world"] = {**data["world"], **world}
        data.update(changes)
        return RunConfig.model_validate(data)

    def check_overrides_strict(self, changes: Mapping[str, Any]) -> None:
        """``changes`` (as :meth:`with_overrides` takes them) validated field by field as JSON
        in strict mode, for the service's input: ``true`` is no count and ``null`` no table
        (the lax validation, for files and code, reads them as 1 and as unset). Field by field
        because RunConfig's before-validator would make it Python mode, where a JSON array is
        no tuple. Raises ValueError 'field.path: reason'; unknown fields are left to
        :meth:`with_overrides`, which names them."""
        world = self.world.model_dump(mode="json")
        parts: dict[str, tuple[Any, Any]] = {
            "world": (WorldConfig, lambda v: {**world, **v}),
            "level0": (Level0Settings, None),
            "level1": (Level1Settings, None),
        }
        for key, value in changes.items():
            field = RunConfig.model_fields.get(key)
            if field is None or (key == "focus_edge" and value is None):
                continue  # unknown: the lax validation names it; a None focus_edge: unset
            model, merge = parts.get(key, (field.annotation, None))
            if merge is not None and isinstance(value, dict):
                value = merge(value)
            try:
                TypeAdapter(model).validate_json(json.dumps(value), strict=True)
            except ValidationError as e:
                err = e.errors()[0]
                loc = ".".join(str(p) for p in (key, *err["loc"]))
                raise ValueError(f"{loc}: {err['msg']}") from None

    @classmethod
    def from_file(cls, path: str | Path, base: RunConfig | None = None) -> RunConfig:
        """Load a JSON or TOML file (:func:`read_config_file`); its keys override ``base``
        (default: the defaults)."""
        return (base or cls()).with_overrides(**read_config_file(path))


def validation_message(e: ValidationError) -> str:
    """First error of a pydantic ValidationError as 'field: reason'."""
    err = e.errors()[0]
    loc = ".".join(str(p) for p in err["loc"])
    msg = str(err["msg"]).removeprefix("Value error, ")
    return f"{loc}: {msg}" if loc else msg
