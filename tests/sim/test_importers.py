"""CEC-12 .evrp and Schneider E-VRPTW instances as worlds: the mapping and the errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.world import generate_world
from sim.worlds import WorldFileError, detect_format, parse_world, read_world
from sim.worlds.units import metres_per_unit

DATA = Path(__file__).resolve().parents[1] / "data" / "worlds"
TINY_EVRP = (DATA / "tiny.evrp").read_text()
TINY_TXT = (DATA / "tiny.txt").read_text()


def test_cec12_e_n22_k4() -> None:
    source = read_world(DATA / "E-n22-k4.evrp")
    cfg = source.config
    assert (source.format, source.name) == ("evrp", "E-n22-k4")
    assert (cfg.n_customers, cfg.n_chargers, cfg.n_vehicles) == (21, 8, 4)
    scale = metres_per_unit(94, 1.2, 0.5)
    assert scale == pytest.approx(2.5532, abs=1e-4)
    world = generate_world(cfg, 0)
    # depot node 1, customers 2..22, stations 23..30 in file order
    np.testing.assert_allclose(world.positions[0], [145 * scale, 215 * scale])
    np.testing.assert_allclose(world.positions[1], [151 * scale, 264 * scale])
    np.testing.assert_allclose(world.positions[-1], [155 * scale, 254 * scale])
    # a full battery drives ENERGY_CAPACITY / ENERGY_CONSUMPTION units at the worst α
    assert cfg.battery / cfg.alpha_max / scale == pytest.approx(94 / 1.2)
    said = " ".join(source.warnings)
    for dropped in ("CAPACITY = 6000", "OPTIMAL_VALUE", "DEMAND_SECTION", "time_limit 160 s"):
        assert dropped in said


def test_schneider_c101c10() -> None:
    source = read_world(DATA / "c101C10.txt")
    cfg = source.config
    assert source.format == "evrptw"
    assert (cfg.n_customers, cfg.n_chargers, cfg.n_vehicles) == (10, 5, 2)
    scale = metres_per_unit(77.75, 1.0, 0.5)
    second = scale * 1.0 / 6.5  # one time unit: v = 1 unit per time unit at 6.5 m/s
    assert cfg.time_limit == pytest.approx(1236 * second)
    assert cfg.charge_rate == pytest.approx(100 / (3.47 * 77.75 * second))
    world = generate_world(cfg, 0)
    # S0 is a charger at the depot's position, after the ten customers
    np.testing.assert_allclose(world.positions[11], world.positions[0])
    np.testing.assert_allclose(world.positions[1], [58 * scale, 75 * scale])
    said = " ".join(source.warnings)
    for dropped in ("C = 200", "demand dropped on 10", "time windows", "ServiceTime dropped on 10"):
        assert dropped in said


def test_the_format_is_known_by_extension_or_content() -> None:
    assert detect_format(TINY_TXT) == "evrptw"
    assert detect_format(TINY_EVRP) == "evrp"
    assert detect_format('{"nodes": []}') == "json"
    assert detect_format('name = "x"') == "toml"
    assert detect_format(TINY_EVRP, "w.toml") == "toml"
    assert parse_world(TINY_TXT).config.n_chargers == 2


def test_the_tiny_instances_map_their_parameters() -> None:
    evrp = parse_world(TINY_EVRP, source="tiny.evrp")
    assert (evrp.config.n_customers, evrp.config.n_chargers, evrp.config.n_vehicles) == (4, 2, 2)
    assert evrp.description == "tiny; four customers, two stations (hierctl tests)"
    txt = parse_world(TINY_TXT, source="tiny.txt")
    # a window narrower than the day (C2) and service times: dropped with a warning each
    said = " ".join(txt.warnings)
    assert "time windows (ReadyTime, DueDate) dropped on 1 customers" in said
    assert "ServiceTime dropped on 4 customers (20 time units in all)" in said


def _line(text: str, needle: str, occurrence: int = 1) -> int:
    return [n for n, line in enumerate(text.splitlines(), start=1) if needle in line][
        occurrence - 1
    ]


@pytest.mark.parametrize(
    ("old", "new", "needle", "field", "reason"),
    [
        ("NODE_COORD_SECTION\n", "", "1 50 50", "", "a row outside any section"),
        ("DEPOT_SECTION\n1\n-1\n", "", "-1", "DEPOT_SECTION", "missing"),
        ("ENERGY_CAPACITY: 100\n", "", "-1", "ENERGY_CAPACITY", "missing"),
        ("6\n7\n", "6\n6\n", "6", "STATIONS_COORD_SECTION", "node 6 listed twice"),
        ("3 80 30", "3 80 3O", "3 80 3O", "NODE_COORD_SECTION", "not numbers"),
        ("DEPOT_SECTION\n1\n", "DEPOT_SECTION\n", "DEPOT_SECTION", "DEPOT_SECTION",
         "need one depot, got 0"),
        ("ENERGY_CONSUMPTION: 0.5", "ENERGY_CONSUMPTION: half", "ENERGY_CONSUMPTION: half",
         "ENERGY_CONSUMPTION", "not a number"),
        ("STATIONS: 2", "STATIONS: 3", "STATIONS: 3", "STATIONS", "3 stations announced"),
        ("6\n7\n", "5\n7\n", "5", "STATIONS_COORD_SECTION", "node 5 is a customer"),
        ("EUC_2D", "GEO", "EDGE_WEIGHT_FORMAT: GEO", "EDGE_WEIGHT_FORMAT", "only EUC_2D"),
        ("7 65 50\n", "7 65 50\n4 1 1\n", "4 1 1", "NODE_COORD_SECTION", "node 4 listed twice"),
    ],
)  # fmt: skip
def test_a_bad_evrp_file_names_the_line(
    old: str, new: str, needle: str, field: str, reason: str
) -> None:
    assert old in TINY_EVRP
    text = TINY_EVRP.replace(old, new, 1)
    with pytest.raises(WorldFileError) as e:
        parse_world(text, "evrp", "bad.evrp")
    occurrence = 2 if reason == "node 6 listed twice" else 1
    if needle == "-1":  # read to the end
        assert e.value.line == len(text.splitlines())
    else:
        exact = [n for n, line in enumerate(text.splitlines(), start=1) if line.strip() == needle]
        assert e.value.line == exact[occurrence - 1], str(e.value)
    assert e.value.field == field
    assert reason in e.value.reason, str(e.value)


@pytest.mark.parametrize(
    ("old", "new", "needle", "occurrence", "field", "reason"),
    [
        ("S1         f", "S0         f", "S0", 2, "StringID", "S0 listed twice (first at line 3)"),
        ("20.0       30.0", "20.0       north", "north", 1, "y", "not a number"),
        ("D0         d", "D0         c", "v average", 1, "Type", "need one depot"),
        ("Q Vehicle fuel tank capacity /100.0/\n", "", "v average", 1, "Q", "missing"),
        ("Q Vehicle fuel tank capacity /100.0/", "Q Vehicle fuel tank capacity /lots/",
         "Q Vehicle", 1, "Q", "not a number"),
        ("C3         c", "C3         x", "C3", 1, "Type", "d, f or c"),
        ("StringID   Type", "Name   Type", "Name", 1, "", "the first row must be the header"),
        ("S1         f          35.0       50.0       0.0        0.0        200.0      0.0",
         "S1         f          35.0       50.0", "S1", 1, "", "need 8 columns, got 4"),
    ],
)  # fmt: skip
def test_a_bad_evrptw_file_names_the_line(
    old: str, new: str, needle: str, occurrence: int, field: str, reason: str
) -> None:
    assert old in TINY_TXT
    text = TINY_TXT.replace(old, new, 1)
    with pytest.raises(WorldFileError) as e:
        parse_world(text, "evrptw", "bad.txt")
    assert e.value.line == _line(text, needle, occurrence), str(e.value)
    assert e.value.field == field
    assert reason in e.value.reason, str(e.value)
    assert str(e.value).startswith(f"bad.txt, line {e.value.line}: ")


def test_the_cec12_instance_runs_a_day_deterministically() -> None:
    from sim.config import RunConfig
    from sim.engine import Engine

    cfg = RunConfig().with_overrides(
        world=read_world(DATA / "E-n22-k4.evrp").config, days=1, record_traces=False
    )
    a, b = Engine(cfg).run(), Engine(cfg).run()
    day = a.days[0]
    assert day.customers_planned == 21 and day.failures == 0  # every customer, 4 vehicles
    assert [v.min_soc_actual for v in day.vehicles] == [
        v.min_soc_actual for v in b.days[0].vehicles
    ]
