"""Test tiers, one home: every test gets the marker of where it lives (tests mirror the
package layout), so no test file declares its own and none can be left out.

- ``unit``: ``tests/planners``, ``tests/controllers`` (Level 1 and Level 0 alone), and
  ``tests/test_architecture_doc.py`` (docs/architecture.md against the modules: file reads);
- ``engine``: ``tests/sim`` (world, plant, SimPy engine, findings, figures);
- ``service``: ``tests/app`` (CLI, store, migrations, API, Dask runs on real servers);
- ``browser``: the dashboard's Playwright tests (``tests/app/test_dashboard*.py``);
- ``packaging``: ``tests/test_packaging.py`` (wheel, Docker context).

Fast local loop: ``pytest -m "unit or engine"``; the README's command runs every tier.
"""

from __future__ import annotations

from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parent
_BY_DIRECTORY = {"planners": "unit", "controllers": "unit", "sim": "engine", "app": "service"}
# the test modules directly under tests/, each by what it costs
_TOP_LEVEL = {
    "test_packaging.py": "packaging",
    "test_architecture_doc.py": "unit",
    "test_layering.py": "unit",
    "test_environment.py": "unit",
}


def tier(path: Path) -> str:
    """The tier of the test module at ``path``."""
    rel = path.resolve().relative_to(_TESTS)
    if rel.parts[0] == "app" and rel.name.startswith("test_dashboard"):
        return "browser"
    if len(rel.parts) == 1:
        if rel.name not in _TOP_LEVEL:
            raise KeyError(f"tests/{rel.name}: give it a tier in _TOP_LEVEL (tests/conftest.py)")
        return _TOP_LEVEL[rel.name]
    return _BY_DIRECTORY[rel.parts[0]]


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        item.add_marker(tier(Path(str(item.path))))
