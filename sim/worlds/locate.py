"""The line of a key in a TOML or JSON text, so that a validation error can name it.

Both formats are parsed by the standard library, which keeps no positions; these scanners
walk the text once more for the one path an error names (``("nodes", 3, "x")``). Best
effort: a path they cannot follow gives the line of its deepest part they found.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence

Path = Sequence[str | int]

_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-\"' ]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-]+|\"[^\"]*\")\s*=")


def toml_line(text: str, path: Path) -> int | None:
    """1-based line of ``path`` in a TOML text: a key, or the header of its table."""
    if not path:
        return None
    best: int | None = None
    table: list[str | int] = []
    counts: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        header = _HEADER.match(line)
        if header:
            name = header.group(2).replace('"', "").replace("'", "")
            if header.group(1) == "[[":
                counts[name] = counts.get(name, -1) + 1
                table = [*name.split("."), counts[name]]
            else:
                table = list(name.split("."))
            if list(table[: len(path)]) == list(path):
                return number  # the path names this table (or array of tables) itself
            if _prefix(table, path):
                best = number
            continue
        key = _KEY.match(line)
        if key is None:
            continue
        full = [*table, key.group(1).strip('"')]
        if list(path[: len(full)]) == full:
            return number
    return best


def _prefix(table: list[str | int], path: Path) -> bool:
    return len(table) <= len(path) and list(path[: len(table)]) == table


def json_line(text: str, path: Path) -> int | None:
    """1-based line of ``path`` in a JSON text: the key (or array item) it names."""
    decoder = json.JSONDecoder()
    pos = _skip(text, 0)
    found: int | None = None
    for part in path:
        if pos >= len(text):
            break
        if text[pos] == "{" and isinstance(part, str):
            at = _object_member(text, pos, part, decoder)
        elif text[pos] == "[" and isinstance(part, int):
            at = _array_item(text, pos, part, decoder)
        else:
            break
        if at is None:
            break
        found, pos = at
    return None if found is None else text.count("\n", 0, found) + 1


def _skip(text: str, pos: int) -> int:
    while pos < len(text) and text[pos] in " \t\r\n":
        pos += 1
    return pos


def _object_member(
    text: str, pos: int, name: str, decoder: json.JSONDecoder
) -> tuple[int, int] | None:
    """(offset of the key, offset of its value) of member ``name`` of the object at ``pos``."""
    pos = _skip(text, pos + 1)
    while pos < len(text) and text[pos] == '"':
        key, end = json.decoder.scanstring(text, pos + 1)  # type: ignore[attr-defined]
        value = _skip(text, _skip(text, end) + 1)  # past the colon
        if key == name:
            return pos, value
        _, after = decoder.raw_decode(text, value)
        pos = _skip(text, after)
        if pos < len(text) and text[pos] == ",":
            pos = _skip(text, pos + 1)
    return None


def _array_item(
    text: str, pos: int, index: int, decoder: json.JSONDecoder
) -> tuple[int, int] | None:
    pos = _skip(text, pos + 1)
    for k in range(index + 1):
        if pos >= len(text) or text[pos] == "]":
            return None
        if k == index:
            return pos, pos
        _, after = decoder.raw_decode(text, pos)
        pos = _skip(text, after)
        if pos < len(text) and text[pos] == ",":
            pos = _skip(text, pos + 1)
    return None
