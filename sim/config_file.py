"""Reading a config file: the one loader of the run and world configs' JSON and TOML files.

:meth:`sim.config.RunConfig.from_file`, :meth:`sim.world.WorldConfig.from_file` and the
study command's ``--config`` take their table from :func:`read_config_file`, so a file means
the same everywhere and every error names the file and what is wrong in it.
"""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path
from typing import Any


def read_config_file(path: str | Path) -> dict[str, Any]:
    """The top-level table of a ``.json`` or ``.toml`` file; a ValueError starting with the
    path says why there is none (missing, a directory, unreadable, malformed, not a table)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a directory, not a config file")
    if path.suffix not in (".json", ".toml"):
        raise ValueError(f"{path}: config files must be .json or .toml, not {path.suffix!r}")
    if not path.is_file():
        raise ValueError(f"{path}: no such config file")
    try:
        text = path.read_text()
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except tomllib.TOMLDecodeError as e:
        # Python 3.11 puts the position only in the text: "Invalid value (at line 1, column 8)"
        m = re.fullmatch(r"(.*) \((at line \d+, column \d+|at end of document)\)", str(e))
        where, what = (m.group(2), m.group(1)) if m else ("", str(e))
        raise ValueError(f"{path}: invalid TOML {where}: {what}" if where else
                         f"{path}: invalid TOML: {what}") from None  # fmt: skip
    except json.JSONDecodeError as e:
        raise ValueError(
            f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}"
        ) from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text file (not UTF-8)") from None
    except OSError as e:
        raise ValueError(f"{path}: cannot read: {e.strerror}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: the top level must be a table/object")
    return data
