"""The world file: explicit nodes and the world's parameters, in TOML or JSON.

Top-level keys: ``name`` and ``description`` (optional), ``nodes`` (a list of tables: id,
kind, x, y in metres), ``edges`` (optional: i, j and alpha_min/alpha_max and/or v_max),
and any :class:`sim.world.WorldConfig` parameter except those the nodes fix or that only
shape a drawn layout (``n_customers``, ``n_chargers``, ``grid_size``, ``depot_at_center``,
``resample_*``). Unknown keys are errors naming the file, line and field (docs/world.md).
"""

from __future__ import annotations

import json
import re
import tomllib
from collections.abc import Callable
from typing import Any

from pydantic import ValidationError

from sim.layout import Layout
from sim.world import WorldConfig
from sim.worlds.errors import WorldFileError
from sim.worlds.locate import json_line, toml_line
from sim.worlds.source import WorldFormat, WorldSource

_META = ("name", "description")
_LAYOUT = ("nodes", "edges")
# WorldConfig fields a world file cannot set, and why
_FIXED = {
    "n_customers": "set by the nodes (count of kind 'customer')",
    "n_chargers": "set by the nodes (count of kind 'charger')",
    "grid_size": "the nodes give the positions (grid_size becomes their extent)",
    "depot_at_center": "shapes a drawn layout only; the nodes give the positions",
    "resample_unreachable": "redraws a drawn layout; not with explicit nodes",
    "resample_attempts": "redraws a drawn layout; not with explicit nodes",
    "layout": "write nodes and edges at the top level",
}
_MEMBERS = {"str", "int", "float", "bool", "constrained-str", "literal"}
_PATH_PREFIX = re.compile(r"^((?:nodes|edges)(?:\.\w+)*): (.*)$", re.DOTALL)


def parse_world_file(text: str, fmt: WorldFormat, source: str) -> WorldSource:
    """Validate a TOML or JSON world file; :class:`WorldFileError` names line and field."""
    data = _decode(text, fmt, source)
    locate: Callable[[list[str | int]], int | None] = (
        (lambda p: toml_line(text, p)) if fmt == "toml" else (lambda p: json_line(text, p))
    )

    def fail(path: list[str | int], reason: str) -> WorldFileError:
        field = ".".join(str(p) for p in path)
        return WorldFileError(source, reason, locate(path) if path else None, field)

    if not isinstance(data, dict):
        raise WorldFileError(source, "the top level must be a table/object")
    for key in data:
        if key in _FIXED:
            raise fail([key], f"not a world-file key: {_FIXED[key]}")
    for key in _META:
        if key in data and not isinstance(data[key], str):
            raise fail([key], "must be a string")
    try:
        layout = Layout.model_validate({k: data[k] for k in _LAYOUT if k in data})
    except ValidationError as e:
        raise _first_error(e, fail) from None
    params = {k: v for k, v in data.items() if k not in (*_META, *_LAYOUT)}
    try:
        config = WorldConfig.model_validate(
            {
                **params,
                "n_customers": layout.count("customer"),
                "n_chargers": layout.count("charger"),
                "grid_size": layout.extent(),
                "layout": layout,
            }
        )
    except ValidationError as e:
        raise _first_error(e, fail) from None
    name = data.get("name") or source.rsplit("/", 1)[-1].rsplit(".", 1)[0]
    return WorldSource(config, fmt, name, data.get("description", ""))


def _decode(text: str, fmt: WorldFormat, source: str) -> Any:
    try:
        return tomllib.loads(text) if fmt == "toml" else json.loads(text)
    except tomllib.TOMLDecodeError as e:
        # Python 3.11 puts the position only in the text: "Invalid value (at line 1, column 8)"
        m = re.fullmatch(r"(.*) \(at line (\d+), column \d+\)", str(e))
        if m:
            raise WorldFileError(source, f"invalid TOML: {m.group(1)}", int(m.group(2))) from None
        raise WorldFileError(source, f"invalid TOML: {e}") from None
    except json.JSONDecodeError as e:
        raise WorldFileError(source, f"invalid JSON: {e.msg}", e.lineno) from None


def _first_error(
    e: ValidationError, fail: Callable[[list[str | int], str], WorldFileError]
) -> WorldFileError:
    """The first pydantic error as a WorldFileError at the line of its field."""
    err = e.errors()[0]
    # the loc without "layout" and the union members pydantic names ("str", "int", ...)
    path: list[str | int] = [p for p in err["loc"] if p != "layout" and p not in _MEMBERS]
    reason = str(err["msg"]).removeprefix("Value error, ")
    if err["type"] == "extra_forbidden":
        reason = "unknown key"
    elif err["type"] == "missing":
        reason = "missing (required)"
    # a model-level check names its own path: "nodes.3.id: ..." or "layout.edges.2: ..."
    m = _PATH_PREFIX.match(reason.removeprefix("layout."))
    if m and not [p for p in path if p not in _LAYOUT]:
        path = [int(p) if p.isdigit() else p for p in m.group(1).split(".")]
        reason = m.group(2)
    first = re.match(r"(\w+) ", reason)
    if not path and first and first.group(1) in WorldConfig.model_fields:
        path = [first.group(1)]  # "alpha_min (0.6) must be below alpha_max (0.5)"
    return fail(path, reason)
