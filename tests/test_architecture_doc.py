"""docs/architecture.md against the code: every module of the four packages is named there,
and every module it names exists.

A name is a backticked path ending in ``.py`` or ``/`` (a folder). It is read relative to
its package where the doc gives one: in a section headed ``## ... (`pkg/`)`` and in a row of
the packages table whose first cell is `` `pkg/` ``; elsewhere only full paths
(``sim/study.py``) count. Paths into the repository's other folders (``tests/``, ``docs/``)
are not modules. A sub-package named as a folder (``commands/``, ``figures/``)
covers its files; a package's own folder (``sim/``) covers none.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "architecture.md"
PACKAGES = ("app", "sim", "planners", "controllers")
OTHER_ROOTS = ("tests", "docs", "bench", "migrations")  # folders of the repo, not modules

_HEADING = re.compile(r"^##\s.*\(`(\w+)/`\)\s*$")
_ROW = re.compile(r"^\|\s*`(\w+)/`\s*\|")
_NAME = re.compile(r"^[A-Za-z_][\w/]*(\.py|/)$")


def modules() -> set[str]:
    """Every module file of the packages, as a path from the repository root."""
    return {
        p.relative_to(ROOT).as_posix()
        for pkg in PACKAGES
        for p in (ROOT / pkg).rglob("*.py")
        if p.name != "__init__.py"
    }


def named(text: str) -> set[str]:
    """The paths the doc names, from the repository root (folders end in '/')."""
    out: set[str] = set()
    section: str | None = None
    for line in text.splitlines():
        if line.startswith("## "):
            m = _HEADING.match(line)
            section = m.group(1) if m else None
        row = _ROW.match(line)
        context = row.group(1) if row and row.group(1) in PACKAGES else section
        for token in re.findall(r"`([^`]+)`", line):
            if not _NAME.match(token) or token.split("/")[0] in OTHER_ROOTS:
                continue
            if token.split("/")[0] in PACKAGES:
                out.add(token)
            elif context is not None:
                out.add(f"{context}/{token}")
    return out


def test_the_parser_reads_sections_rows_and_full_paths() -> None:
    text = "\n".join(
        [
            "| `sim/` | the engine (`layout.py`, `worlds/`) | `controllers` |",
            "## The service's modules (`app/`)",
            "| `cli.py`, `commands/` | the CLI; see `sim/study.py` and `/api/v1` |",
            "| `db/` | models, Alembic (`db/migrate.py`), the golden files (`tests/data/`) |",
            "## Documents",
            "- `docs/level0.md`, `runs.py`, `planners/sa1.py`",
        ]
    )
    assert named(text) == {
        "sim/",
        "app/",
        "sim/layout.py",
        "sim/worlds/",
        "app/cli.py",
        "app/commands/",
        "app/db/",
        "app/db/migrate.py",
        "sim/study.py",
        "planners/sa1.py",
    }


def test_every_module_is_named_in_the_architecture_doc() -> None:
    names = named(DOC.read_text(encoding="utf-8"))
    # a sub-package's folder covers its files; a package's own folder is no description
    folders = [n for n in names if n.endswith("/") and n.count("/") >= 2]
    missing = sorted(
        m for m in modules() if m not in names and not any(m.startswith(f) for f in folders)
    )
    assert not missing, f"modules docs/architecture.md does not name: {missing}"


def test_every_module_the_architecture_doc_names_exists() -> None:
    names = named(DOC.read_text(encoding="utf-8"))
    gone = sorted(n for n in names if not (ROOT / n).exists())
    assert not gone, f"docs/architecture.md names what does not exist: {gone}"
    wrong_kind = sorted(n for n in names if n.endswith("/") != (ROOT / n).is_dir())
    assert not wrong_kind, f"docs/architecture.md names files as folders or back: {wrong_kind}"
