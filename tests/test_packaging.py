"""The package as pip installs it (a wheel, not the editable checkout) holds what it reads at
run time: the dashboard's page and its ES modules, the migrations and the presets' world files.
The Docker image installs it this way."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "app", "sim", "planners", "controllers", "migrations")

CHECK = """
import sys
from pathlib import Path
import app
assert Path(app.__file__).is_relative_to(sys.argv[1]), app.__file__
from starlette.testclient import TestClient
from app.db.migrate import current, upgrade
from app.main import create_app
from app.settings import Settings
page = TestClient(create_app(Settings(startup_tasks=False))).get("/")
assert page.status_code == 200 and "<html" in page.text.lower(), page.status_code
# every file of the page's static folder (its ES modules under js/ too) is in the wheel and
# served; the scripts as JavaScript (a module script of another type does not run)
client = TestClient(create_app(Settings(startup_tasks=False)))
source = Path(sys.argv[3])
files = sorted(p.relative_to(source).as_posix() for p in source.rglob("*") if p.is_file())
assert "dashboard.js" in files and "js/api.js" in files, files
for name in files:
    r = client.get(f"/dashboard/static/{name}")
    assert r.status_code == 200, (name, r.status_code)
    if name.endswith(".js"):
        assert r.headers["content-type"].startswith("text/javascript"), (name, r.headers)
from sim.presets import preset
assert preset("rover").world.layout is not None and preset("delivery").world.n_vehicles == 4
url = f"sqlite:///{sys.argv[2]}"
upgrade(url)
print("ok", current(url))
"""


def test_the_built_wheel_serves_the_dashboard_and_migrates(tmp_path) -> None:
    src = tmp_path / "src"
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy(path, src / name)
    wheels, target = tmp_path / "wheels", tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", wheels, src], check=True, timeout=300)
    (wheel,) = wheels.glob("hierctl-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", target, wheel], check=True)
    out = subprocess.run(
        [sys.executable, "-c", CHECK, target, tmp_path / "h.db", src / "app/dashboard/static"],
        env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.startswith("ok")
