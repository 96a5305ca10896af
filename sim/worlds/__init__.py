"""World sources: world files (TOML, JSON) and importers of standard EVRP instances.

:func:`read_world` reads a file, :func:`parse_world` a text (the API's upload); both give a
:class:`WorldSource` whose ``config`` is a :class:`sim.world.WorldConfig` with its layout.
"""

from __future__ import annotations

from pathlib import Path

from sim.worlds.cec import parse_evrp
from sim.worlds.errors import WorldFileError
from sim.worlds.file import parse_world_file
from sim.worlds.schneider import COLUMNS, parse_evrptw
from sim.worlds.source import FORMATS, WorldFormat, WorldSource

__all__ = [
    "FORMATS",
    "WorldFileError",
    "WorldFormat",
    "WorldSource",
    "detect_format",
    "parse_world",
    "read_world",
]

_BY_SUFFIX: dict[str, WorldFormat] = {".toml": "toml", ".json": "json", ".evrp": "evrp"}


def detect_format(text: str, name: str = "") -> WorldFormat:
    """The format of a world source: by the name's extension, else by the content."""
    suffix = Path(name).suffix.lower()
    if suffix in _BY_SUFFIX:
        return _BY_SUFFIX[suffix]
    first = next((line.split() for line in text.splitlines() if line.strip()), [])
    if first[:2] == list(COLUMNS[:2]):
        return "evrptw"
    if "NODE_COORD_SECTION" in text:
        return "evrp"
    return "json" if text.lstrip().startswith(("{", "[")) else "toml"


def parse_world(text: str, fmt: WorldFormat | None = None, source: str = "world") -> WorldSource:
    """A world from the text of a file in one of :data:`FORMATS` (detected when None)."""
    fmt = fmt or detect_format(text, source)
    if fmt == "evrp":
        return parse_evrp(text, source)
    if fmt == "evrptw":
        return parse_evrptw(text, source)
    return parse_world_file(text, fmt, source)


def read_world(path: str | Path) -> WorldSource:
    """A world from a file; every error is a :class:`WorldFileError` naming the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except IsADirectoryError:
        raise WorldFileError(str(path), "a directory, not a world file") from None
    except FileNotFoundError:
        raise WorldFileError(str(path), "no such file") from None
    except UnicodeDecodeError:
        raise WorldFileError(str(path), "not a text file (not UTF-8)") from None
    except OSError as e:
        raise WorldFileError(str(path), f"cannot read: {e.strerror}") from None
    return parse_world(text, detect_format(text, path.name), str(path))
