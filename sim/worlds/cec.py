"""The CEC-12 EVRP competition format (``.evrp``) as a world (docs/world.md, *Importers*).

Header lines ``KEY: value`` (VEHICLES, DIMENSION, STATIONS, CAPACITY, ENERGY_CAPACITY,
ENERGY_CONSUMPTION, EDGE_WEIGHT_FORMAT, ...), then the sections NODE_COORD_SECTION
(``id x y`` for the depot, customers and stations), DEMAND_SECTION (``id demand``),
STATIONS_COORD_SECTION (station ids), DEPOT_SECTION (ids ended by -1) and EOF. Nodes
1..DIMENSION are the depot and the customers; the stations are listed by id.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

from pydantic import ValidationError

from sim.layout import Layout, LayoutNode
from sim.world import WorldConfig
from sim.worlds.errors import WorldFileError
from sim.worlds.source import WorldSource
from sim.worlds.units import DEFAULTS, metres_per_unit

SECTIONS = ("NODE_COORD_SECTION", "DEMAND_SECTION", "STATIONS_COORD_SECTION", "DEPOT_SECTION")
REQUIRED_HEADERS = ("VEHICLES", "DIMENSION", "ENERGY_CAPACITY", "ENERGY_CONSUMPTION")
REQUIRED_SECTIONS = ("NODE_COORD_SECTION", "STATIONS_COORD_SECTION", "DEPOT_SECTION")
# headers read, and headers dropped with the reason a warning gives
_READ = {"NAME", "COMMENT", "TYPE", "EDGE_WEIGHT_FORMAT", "STATIONS", *REQUIRED_HEADERS}
_DROPPED = {
    "CAPACITY": "load capacity: the model carries no load",
    "OPTIMAL_VALUE": "best known distance of the instance's objective, not the model's",
}
_HEADER = re.compile(r"^\s*([A-Za-z_]+)\s*:\s*(.*?)\s*$")


@dataclass
class _Parsed:
    headers: dict[str, tuple[str, int]] = field(default_factory=dict)
    sections: dict[str, list[tuple[list[str], int]]] = field(default_factory=dict)
    section_line: dict[str, int] = field(default_factory=dict)


def parse_evrp(text: str, source: str) -> WorldSource:
    """Read a CEC-12 instance; a :class:`WorldFileError` names the line at fault."""
    parsed = _split(text, source)
    last = max(1, len(text.splitlines()))  # errors "read to the end" name the last line
    for key in REQUIRED_HEADERS:
        if key not in parsed.headers:
            raise WorldFileError(source, f"header {key} missing (read to the end)", last, key)
    for name in REQUIRED_SECTIONS:
        if name not in parsed.sections:
            raise WorldFileError(source, f"section {name} missing (read to the end)", last, name)
    warnings: list[str] = []

    def number(key: str, kind: Callable[[str], float] = float) -> float:
        value, line = parsed.headers[key]
        try:
            return kind(value)
        except ValueError:
            raise WorldFileError(source, f"{value!r} is not a number", line, key) from None

    fmt = parsed.headers.get("EDGE_WEIGHT_FORMAT", ("EUC_2D", 0))
    if fmt[0] != "EUC_2D":
        raise WorldFileError(source, f"{fmt[0]!r}: only EUC_2D", fmt[1], "EDGE_WEIGHT_FORMAT")
    vehicles, dimension = int(number("VEHICLES", int)), int(number("DIMENSION", int))
    capacity, consumption = number("ENERGY_CAPACITY"), number("ENERGY_CONSUMPTION")
    for key, value in (("ENERGY_CAPACITY", capacity), ("ENERGY_CONSUMPTION", consumption)):
        if value <= 0:
            raise WorldFileError(source, "must be positive", parsed.headers[key][1], key)

    coords = _coordinates(parsed, source)
    stations = _ids(parsed, "STATIONS_COORD_SECTION", source, coords, unique=True)
    depots = _ids(parsed, "DEPOT_SECTION", source, coords, unique=True, end=-1)
    if len(depots) != 1:
        line = parsed.section_line["DEPOT_SECTION"]
        raise WorldFileError(source, f"need one depot, got {len(depots)}", line, "DEPOT_SECTION")
    depot = depots[0][0]
    for sid, line in stations:
        if sid == depot:
            raise WorldFileError(source, f"node {sid} is the depot", line, "STATIONS_COORD_SECTION")
        if sid <= dimension:
            raise WorldFileError(
                source,
                f"node {sid} is a customer (nodes 1..DIMENSION = {dimension} are depot and "
                "customers)",
                line,
                "STATIONS_COORD_SECTION",
            )
    if "STATIONS" in parsed.headers and number("STATIONS", int) != len(stations):
        raise WorldFileError(
            source,
            f"{int(number('STATIONS', int))} stations announced, {len(stations)} listed",
            parsed.headers["STATIONS"][1],
            "STATIONS",
        )
    station_ids = {s for s, _ in stations}
    for nid, (_, _, line) in coords.items():
        if nid > dimension and nid not in station_ids:
            raise WorldFileError(
                source,
                f"node {nid} is beyond DIMENSION ({dimension}) and not a station",
                line,
                "NODE_COORD_SECTION",
            )
    customers = [n for n in coords if n <= dimension and n != depot]
    if len(customers) + 1 != dimension:
        raise WorldFileError(
            source,
            f"DIMENSION {dimension} announces {dimension - 1} customers, "
            f"{len(customers)} have coordinates",
            parsed.headers["DIMENSION"][1],
            "DIMENSION",
        )

    scale = metres_per_unit(capacity, consumption, DEFAULTS.alpha_max)
    nodes = [_node(depot, "depot", coords, scale)]
    nodes += [_node(c, "customer", coords, scale) for c in customers]
    nodes += [_node(s, "charger", coords, scale) for s, _ in stations]
    warnings += [
        f"{key} = {parsed.headers[key][0]} dropped ({why})"
        for key, why in _DROPPED.items()
        if key in parsed.headers
    ]
    warnings += [
        f"{key} = {value} dropped (not a field of the format's model)"
        for key, (value, _) in parsed.headers.items()
        if key not in _READ and key not in _DROPPED
    ]
    if "DEMAND_SECTION" in parsed.sections:
        warnings.append("DEMAND_SECTION dropped (customer demand: the model carries no load)")
    warnings.append(
        f"coordinates scaled by {scale:.4g} m per unit: ENERGY_CONSUMPTION {consumption:g} per "
        f"unit with ENERGY_CAPACITY {capacity:g} = battery {DEFAULTS.battery:g} becomes the "
        f"worst rate alpha_max {DEFAULTS.alpha_max:g} per metre"
    )
    warnings.append(
        f"no time limit, charging rate or speeds in the format: time_limit "
        f"{DEFAULTS.time_limit:g} s, charge_rate {DEFAULTS.charge_rate:g} SOC/s and speed "
        f"limits U({DEFAULTS.v_min:g}, {DEFAULTS.v_max:g}) m/s (the paper preset's)"
    )
    try:
        layout = Layout(nodes=nodes)
        config = WorldConfig(
            n_vehicles=vehicles,
            n_customers=len(customers),
            n_chargers=len(stations),
            grid_size=layout.extent(),
            layout=layout,
        )
    except ValidationError as e:
        err = e.errors()[0]
        loc = ".".join(str(p) for p in err["loc"]) or "world"
        field_line = parsed.headers.get("VEHICLES", ("", None))[1] if "vehicles" in loc else None
        raise WorldFileError(source, str(err["msg"]), field_line, loc) from None
    name = source.rsplit("/", 1)[-1].removesuffix(".evrp")
    about = [parsed.headers[k][0] for k in ("NAME", "COMMENT") if k in parsed.headers]
    return WorldSource(config, "evrp", name, "; ".join(about), tuple(warnings))


def _split(text: str, source: str) -> _Parsed:
    parsed = _Parsed()
    section: str | None = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        word = line.split()[0].rstrip(":")
        if word == "EOF":
            break
        if word in SECTIONS:
            if word in parsed.sections:
                raise WorldFileError(source, "section listed twice", number, word)
            section = word
            parsed.sections[word] = []
            parsed.section_line[word] = number
            continue
        header = _HEADER.match(line)
        if header and not line[0].isdigit() and not line.startswith("-"):
            key = header.group(1).upper()
            if key in parsed.headers:
                raise WorldFileError(source, "header listed twice", number, key)
            parsed.headers[key] = (header.group(2), number)
            section = None
            continue
        if section is None:
            raise WorldFileError(
                source, f"{line!r}: a row outside any section (a section name missing?)", number
            )
        parsed.sections[section].append((line.split(), number))
    return parsed


def _coordinates(parsed: _Parsed, source: str) -> dict[int, tuple[float, float, int]]:
    coords: dict[int, tuple[float, float, int]] = {}
    for fields, line in parsed.sections["NODE_COORD_SECTION"]:
        if len(fields) != 3:
            raise WorldFileError(source, "need 'id x y'", line, "NODE_COORD_SECTION")
        try:
            nid = int(fields[0])
        except ValueError:
            raise WorldFileError(
                source, f"node id {fields[0]!r} is not an integer", line, "NODE_COORD_SECTION"
            ) from None
        try:
            x, y = float(fields[1]), float(fields[2])
        except ValueError:
            raise WorldFileError(
                source,
                f"coordinates {fields[1]!r} {fields[2]!r} of node {nid} are not numbers",
                line,
                "NODE_COORD_SECTION",
            ) from None
        if nid in coords:
            raise WorldFileError(source, f"node {nid} listed twice", line, "NODE_COORD_SECTION")
        coords[nid] = (x, y, line)
    return coords


def _ids(
    parsed: _Parsed,
    section: str,
    source: str,
    coords: dict[int, tuple[float, float, int]],
    unique: bool,
    end: int | None = None,
) -> list[tuple[int, int]]:
    ids: list[tuple[int, int]] = []
    for fields, line in parsed.sections[section]:
        for value in fields:
            try:
                nid = int(value)
            except ValueError:
                raise WorldFileError(source, f"{value!r} is not a node id", line, section) from None
            if nid == end:
                return ids
            if unique and nid in {i for i, _ in ids}:
                raise WorldFileError(source, f"node {nid} listed twice", line, section)
            if nid not in coords:
                raise WorldFileError(
                    source, f"node {nid} has no coordinates in NODE_COORD_SECTION", line, section
                )
            ids.append((nid, line))
    return ids


def _node(
    nid: int, kind: str, coords: dict[int, tuple[float, float, int]], scale: float
) -> LayoutNode:
    x, y, _ = coords[nid]
    return LayoutNode(id=nid, kind=kind, x=x * scale, y=y * scale)
