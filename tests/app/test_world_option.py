"""`hierctl run --world` and `hierctl reproduce --world`: a world file or instance as the world."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from app.cli import cli
from app.commands.run import build_config

DATA = Path(__file__).resolve().parents[1] / "data" / "worlds"
runner = CliRunner(env={"COLUMNS": "1000"})


def said(output: str) -> str:
    return " ".join(output.replace("│", " ").split())


@pytest.mark.parametrize("name", ["tiny.toml", "tiny.json", "tiny.evrp", "tiny.txt"])
def test_every_format_is_a_world_for_the_run(name: str) -> None:
    cfg = build_config("paper", None, {"days": 2, "seed": 3}, DATA / name)
    assert cfg.world.layout is not None and cfg.world.n_customers == 4
    assert (cfg.days, cfg.seed, cfg.focus_edge) == (2, 3, (0, 4))


def test_the_config_file_applies_on_top_of_the_world(tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text("[world]\ntime_limit = 120.0\n")
    cfg = build_config("paper", tmp_path / "c.toml", {}, DATA / "tiny.toml")
    assert cfg.world.time_limit == 120.0 and cfg.world.n_customers == 4


@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_a_bad_world_file_is_a_usage_error_naming_the_line(command: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.evrp"
    bad.write_text((DATA / "tiny.evrp").read_text().replace("3 80 30", "3 80 x"))
    r = runner.invoke(cli, [command, "--world", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert f"Invalid value for '--world': {bad}, line 14: NODE_COORD_SECTION:" in said(r.output)
    assert "Traceback" not in r.output
    assert not (tmp_path / "o").exists()


def test_run_on_an_instance_prints_its_warnings_and_runs(tmp_path: Path) -> None:
    r = runner.invoke(
        cli, ["run", "--world", str(DATA / "tiny.txt"), "--days", "1", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    assert "ServiceTime dropped on 4 customers" in r.output
    assert "4 customers, 2 chargers, 2 vehicles on the world file's layout" in r.output
    assert (tmp_path / "results.json").is_file()


def test_reproduce_prints_the_warnings_once(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.write_text("a file, not a directory: reproduce stops before any run")
    r = runner.invoke(cli, ["reproduce", "--world", str(DATA / "tiny.evrp"), "--out", str(out)])
    assert r.exit_code == 2, r.output
    assert r.output.count("DEMAND_SECTION dropped") == 1
