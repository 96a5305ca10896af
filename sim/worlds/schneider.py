"""Schneider, Stenger and Goeke's E-VRPTW text format as a world (docs/world.md, *Importers*).

A header row ``StringID Type x y demand ReadyTime DueDate ServiceTime``, one row per node
(type ``d`` depot, ``f`` recharging station, ``c`` customer), then parameter lines such as
``Q Vehicle fuel tank capacity /77.75/`` for Q (battery), C (load capacity), r (consumption
per unit of distance), g (inverse recharging rate: time per unit of energy), v (speed).
"""

from __future__ import annotations

import re

from pydantic import ValidationError

from sim.layout import Layout, LayoutNode
from sim.world import WorldConfig
from sim.worlds.errors import WorldFileError
from sim.worlds.source import WorldSource
from sim.worlds.units import DEFAULTS, mean_speed, metres_per_unit

COLUMNS = ("StringID", "Type", "x", "y", "demand", "ReadyTime", "DueDate", "ServiceTime")
KINDS = {"d": "depot", "f": "charger", "c": "customer"}
REQUIRED_PARAMETERS = ("Q", "r", "g", "v")
_PARAMETER = re.compile(r"^\s*(\w+)\s+[^/]*/\s*([^/]*?)\s*/\s*$")


def parse_evrptw(text: str, source: str) -> WorldSource:
    """Read an E-VRPTW instance; a :class:`WorldFileError` names the line at fault."""
    lines = [(n, raw.strip()) for n, raw in enumerate(text.splitlines(), start=1) if raw.strip()]
    if not lines or lines[0][1].split() != list(COLUMNS):
        where = lines[0][0] if lines else 1
        raise WorldFileError(source, f"the first row must be the header {' '.join(COLUMNS)}", where)
    rows: list[tuple[list[str], int]] = []
    params: dict[str, tuple[float, int]] = {}
    for number, line in lines[1:]:
        parameter = _PARAMETER.match(line)
        if parameter:
            key = parameter.group(1)
            if key in params:
                raise WorldFileError(source, "parameter listed twice", number, key)
            try:
                params[key] = (float(parameter.group(2)), number)
            except ValueError:
                raise WorldFileError(
                    source, f"{parameter.group(2)!r} is not a number", number, key
                ) from None
        elif params:
            raise WorldFileError(source, "a node row after the parameter lines", number)
        else:
            rows.append((line.split(), number))
    last = lines[-1][0]
    for key in REQUIRED_PARAMETERS:
        if key not in params:
            raise WorldFileError(
                source, f"parameter line {key} missing (read to the end)", last, key
            )
        if params[key][0] <= 0:
            raise WorldFileError(source, "must be positive", params[key][1], key)

    nodes: list[tuple[str, str, float, float, list[float], int]] = []
    seen: dict[str, int] = {}
    for fields, number in rows:
        if len(fields) != len(COLUMNS):
            raise WorldFileError(source, f"need {len(COLUMNS)} columns, got {len(fields)}", number)
        sid, kind = fields[0], fields[1]
        if kind not in KINDS:
            raise WorldFileError(source, f"{kind!r}: Type is d, f or c", number, "Type")
        if sid in seen:
            raise WorldFileError(
                source, f"{sid} listed twice (first at line {seen[sid]})", number, "StringID"
            )
        seen[sid] = number
        try:
            values = [float(v) for v in fields[2:]]
        except ValueError:
            bad = next(c for c, v in zip(COLUMNS[2:], fields[2:], strict=True) if not _is_float(v))
            raise WorldFileError(source, f"{sid}: not a number", number, bad) from None
        nodes.append((sid, KINDS[kind], values[0], values[1], values[2:], number))
    depots = [n for n in nodes if n[1] == "depot"]
    if len(depots) != 1:
        raise WorldFileError(source, f"need one depot (type d), got {len(depots)}", last, "Type")

    q, r, g, v = (params[k][0] for k in REQUIRED_PARAMETERS)
    scale = metres_per_unit(q, r, DEFAULTS.alpha_max)
    second_per_unit = scale * v / mean_speed()  # an instance time unit in seconds
    depot = depots[0]
    horizon = depot[4][2]  # the depot's DueDate: the day's end
    warnings = _dropped(nodes, params, scale, second_per_unit, horizon, q, g)
    layout_nodes = [
        LayoutNode(id=sid, kind=kind, x=x * scale, y=y * scale) for sid, kind, x, y, _, _ in nodes
    ]
    try:
        layout = Layout(nodes=layout_nodes)
        config = WorldConfig(
            n_customers=layout.count("customer"),
            n_chargers=layout.count("charger"),
            time_limit=horizon * second_per_unit,
            charge_rate=100.0 / (g * q * second_per_unit),
            grid_size=layout.extent(),
            layout=layout,
        )
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "world"
        raise WorldFileError(
            source, str(err["msg"]).removeprefix("Value error, "), None, loc
        ) from None
    name = source.rsplit("/", 1)[-1].rsplit(".", 1)[0]
    return WorldSource(config, "evrptw", name, "", tuple(warnings))


def _dropped(
    nodes: list[tuple[str, str, float, float, list[float], int]],
    params: dict[str, tuple[float, int]],
    scale: float,
    second_per_unit: float,
    horizon: float,
    q: float,
    g: float,
) -> list[str]:
    """One warning per field of the instance the model drops or converts."""
    customers = [n for n in nodes if n[1] == "customer"]
    out = [
        f"coordinates scaled by {scale:.4g} m per unit: r {params['r'][0]:g} per unit with "
        f"Q {q:g} = battery {DEFAULTS.battery:g} becomes the worst rate alpha_max "
        f"{DEFAULTS.alpha_max:g} per metre",
        f"one time unit = {second_per_unit:.4g} s (v {params['v'][0]:g} units per time unit "
        f"against a mean speed limit of {mean_speed():g} m/s): the depot's DueDate {horizon:g} "
        f"becomes time_limit {horizon * second_per_unit:.4g} s, g {g:g} becomes charge_rate "
        f"{100.0 / (g * q * second_per_unit):.4g} SOC/s",
    ]
    if any(n[4][0] for n in nodes):
        out.append(
            f"demand dropped on {sum(1 for n in nodes if n[4][0])} nodes "
            "(the model carries no load)"
        )
    if "C" in params:
        out.append(f"C = {params['C'][0]:g} dropped (load capacity: the model carries no load)")
    windows = [n for n in customers if n[4][1] > 0 or n[4][2] < horizon]
    if windows:
        out.append(
            f"time windows (ReadyTime, DueDate) dropped on {len(windows)} customers: a customer "
            "may be served at any time before the day's time limit"
        )
    services = [n for n in customers if n[4][3] > 0]
    if services:
        total = sum(n[4][3] for n in services)
        out.append(
            f"ServiceTime dropped on {len(services)} customers ({total:g} time units in all): "
            "a visit costs no time beyond driving"
        )
    stations = [n for n in nodes if n[1] != "customer" and (n[4][1] > 0 or n[4][2] != horizon)]
    if stations:
        out.append(f"time windows of {len(stations)} depot/station rows dropped")
    out += [
        f"{key} = {value:g} dropped (not a field of the model)"
        for key, (value, _) in params.items()
        if key not in (*REQUIRED_PARAMETERS, "C")
    ]
    out.append(f"no fleet size in the format: n_vehicles {DEFAULTS.n_vehicles} (the paper's)")
    return out


def _is_float(value: str) -> bool:
    try:
        float(value)
    except ValueError:
        return False
    return True
