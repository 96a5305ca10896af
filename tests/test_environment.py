"""No code of the service writes the process environment: settings travel as objects.

The CLI builds ``Settings`` from its options and hands them on (app/bootstrap.py, the
server processes, the run tasks' ``WorkerConfig``); the ``HIERCTL_*`` variables are only
*read*, as the default source of settings (app/settings.py) and the tests' faults
(app/execution/faults.py). A write (``os.environ[k] = v``, ``del``, ``update``, ``setdefault``,
``pop``, ``clear``, ``putenv``, ``unsetenv``) would leak into every later command of the
process and into the workers it spawns; this reads every module of ``app/`` and finds none.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_MUTATORS = {"update", "setdefault", "pop", "popitem", "clear", "__setitem__", "__delitem__"}


def _is_environ(node: ast.expr) -> bool:
    """``os.environ`` or a bare ``environ`` (``from os import environ``)."""
    if isinstance(node, ast.Attribute):
        return node.attr == "environ" and isinstance(node.value, ast.Name) and node.value.id == "os"
    return isinstance(node, ast.Name) and node.id == "environ"


def environ_writes(path: Path) -> list[str]:
    """Each write to the environment in the module at ``path``, as ``line: code``."""
    source = path.read_text(encoding="utf-8")
    found: list[tuple[int, str | None]] = []
    for node in ast.walk(ast.parse(source, str(path))):
        hit = False
        if isinstance(node, ast.Assign | ast.AugAssign | ast.AnnAssign | ast.Delete):
            targets = node.targets if isinstance(node, ast.Assign | ast.Delete) else [node.target]
            hit = any(
                _is_environ(t) or (isinstance(t, ast.Subscript) and _is_environ(t.value))
                for t in targets
            )
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            f = node.func
            hit = (f.attr in _MUTATORS and _is_environ(f.value)) or (
                f.attr in ("putenv", "unsetenv")
                and isinstance(f.value, ast.Name)
                and f.value.id == "os"
            )
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            hit = node.func.id in ("putenv", "unsetenv")
        if hit:
            found.append((node.lineno, ast.get_source_segment(source, node)))
    return [f"{line}: {code}" for line, code in sorted(found)]


def test_no_module_of_app_writes_the_environment() -> None:
    wrong = [
        f"{path.relative_to(ROOT)}:{hit}"
        for path in sorted((ROOT / "app").rglob("*.py"))
        for hit in environ_writes(path)
    ]
    assert wrong == []


def test_the_scan_sees_every_kind_of_write(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text(
        "import os\n"
        "from os import environ, putenv\n"
        "os.environ['A'] = '1'\n"
        "os.environ['A'] += '2'\n"
        "del os.environ['A']\n"
        "os.environ.update(A='1')\n"
        "os.environ.setdefault('A', '1')\n"
        "os.environ.pop('A', None)\n"
        "environ['B'] = '1'\n"
        "os.putenv('C', '1')\n"
        "putenv('C', '1')\n"
        "os.environ.get('D')\n"  # reads are fine
        "x = os.environ['D'] if 'D' in os.environ else None\n"
        "env = {**os.environ, 'E': '1'}\n"
        "env['E'] = '2'\n"
    )
    assert sorted(int(hit.split(":")[0]) for hit in environ_writes(module)) == list(range(3, 12))
