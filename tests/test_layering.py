"""The dependency rule of docs/architecture.md, read from every module's imports:
app → sim → planners, controllers; the two levels import neither sim, app nor each other;
app reaches Level 0 only through sim (the settings' strict mode and the edge experiment)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# what each package may import of the others
ALLOWED = {
    "app": {"sim", "planners"},
    "sim": {"planners", "controllers"},
    "planners": set(),
    "controllers": set(),
}


def imported_packages(path: Path) -> set[str]:
    """The project's packages a module imports (at any depth of the file)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        found |= {n.split(".")[0] for n in names} & set(ALLOWED)
    return found


def test_every_import_points_down_the_layers() -> None:
    wrong = []
    for pkg, allowed in ALLOWED.items():
        for path in sorted((ROOT / pkg).rglob("*.py")):
            for other in imported_packages(path) - allowed - {pkg}:
                wrong.append(f"{path.relative_to(ROOT)} imports {other}")
    assert wrong == []


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    bad = tmp_path / "m.py"
    bad.write_text("def f():\n    from app.cli import cli\n    import controllers.batch\n")
    assert imported_packages(bad) == {"app", "controllers"}
