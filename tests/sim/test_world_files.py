"""World files (TOML, JSON): explicit nodes, per-edge overrides, errors naming the line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sim.config import RunConfig
from sim.engine import Engine
from sim.world import NodeKind, WorldConfig, generate_world
from sim.worlds import WorldFileError, parse_world, read_world

DATA = Path(__file__).resolve().parents[1] / "data" / "worlds"
TINY = (DATA / "tiny.toml").read_text()


def test_toml_and_json_give_the_same_world() -> None:
    toml, js = read_world(DATA / "tiny.toml"), read_world(DATA / "tiny.json")
    assert (toml.format, js.format) == ("toml", "json")
    assert toml.config == js.config
    assert toml.name == "tiny" and toml.warnings == ()


def test_nodes_are_numbered_depot_customers_chargers_in_file_order() -> None:
    world = generate_world(read_world(DATA / "tiny.toml").config, seed=0)
    assert world.kinds == (NodeKind.DEPOT,) + (NodeKind.CUSTOMER,) * 4 + (NodeKind.CHARGER,)
    np.testing.assert_array_equal(
        world.positions, [[60, 60], [30, 40], [90, 40], [30, 85], [95, 90], [60, 30]]
    )
    cfg = world.config
    assert (cfg.n_customers, cfg.n_chargers, cfg.n_vehicles, cfg.time_limit) == (4, 1, 2, 90.0)


def test_listed_edges_are_fixed_and_the_others_drawn_from_the_seed() -> None:
    cfg = read_world(DATA / "tiny.toml").config
    bare = cfg.model_copy(update={"layout": cfg.layout.model_copy(update={"edges": []})})
    for seed in (0, 1):
        w, drawn = generate_world(cfg, seed), generate_world(bare, seed)
        # depot-a: both α limits and V_max given; b-d (nodes 2, 4): V_max only
        assert (w.alpha_lo[0, 1], w.alpha_hi[1, 0], w.v_limit[1, 0]) == (0.25, 0.3, 4.0)
        assert w.v_limit[2, 4] == w.v_limit[4, 2] == 9.5
        assert w.alpha_lo[2, 4] == drawn.alpha_lo[2, 4]
        others = np.ones_like(w.v_limit, dtype=bool)
        others[[0, 1, 2, 4], [1, 0, 4, 2]] = False
        np.testing.assert_array_equal(w.v_limit[others], drawn.v_limit[others])
        assert (cfg.alpha_min <= drawn.alpha_lo).all() and (drawn.alpha_hi <= cfg.alpha_max).all()
    assert not np.array_equal(generate_world(cfg, 0).v_limit, generate_world(cfg, 1).v_limit)


def test_a_run_on_a_world_file_is_deterministic() -> None:
    cfg = RunConfig().with_overrides(world=read_world(DATA / "tiny.toml").config, days=1)
    a, b = Engine(cfg).run(), Engine(cfg).run()
    assert a.days[0].customers_served >= 1
    assert [v.traversals[-1].executed_time for v in a.days[0].vehicles if v.traversals] == [
        v.traversals[-1].executed_time for v in b.days[0].vehicles if v.traversals
    ]
    assert a.edges.keys() == b.edges.keys()
    assert [e.observations for e in a.edges.values()] == [e.observations for e in b.edges.values()]
    # the stored config holds the layout, so a worker rebuilds the same world from it
    again = RunConfig.model_validate(a.config)
    np.testing.assert_array_equal(
        generate_world(again.world, 0).positions, generate_world(cfg.world, 0).positions
    )


def _line_of(text: str, needle: str, occurrence: int = 1) -> int:
    lines = [n for n, line in enumerate(text.splitlines(), start=1) if needle in line]
    return lines[occurrence - 1]


@pytest.mark.parametrize(
    ("change", "needle", "occurrence", "field", "reason"),
    [
        (("time_limit = 90.0", "time_limt = 90.0"), "time_limt", 1, "time_limt", "unknown key"),
        (('x = 90.0\ny = 40.0', 'x = 90.0\ny = 40.0\nz = 1'), "z = 1", 1, "nodes.2.z",
         "unknown key"),
        (("x = 30.0\ny = 85.0", 'x = "abc"\ny = 85.0'), 'x = "abc"', 1, "nodes.3.x",
         "valid number"),
        (('id = "b"', 'id = "a"'), 'id = "a"', 2, "nodes.2.id", "listed twice"),
        (('kind = "depot"', 'kind = "customer"'), "[[nodes]]", 1, "nodes", "exactly one depot"),
        (('kind = "depot"', 'kind = "base"'), 'kind = "base"', 1, "nodes.0.kind", "'depot'"),
        (('j = "d"', 'j = "e"'), 'j = "e"', 1, "edges.1.j", "no node 'e'"),
        (("alpha_max = 0.3", "alpha_max = 0.7"), "[[edges]]", 1, "edges.0", "within"),
        (("alpha_max = 0.3\n", ""), "[[edges]]", 1, "edges.0", "together"),
        (("n_vehicles = 2", "n_vehicles = 2\nn_customers = 4"), "n_customers", 1,
         "n_customers", "set by the nodes"),
        (("charge_rate = 3.0", "charge_rate = -3.0"), "charge_rate", 1, "charge_rate",
         "greater than 0"),
        (("time_limit = 90.0", "time_limit = inf"), "time_limit", 1, "time_limit", "finite"),
    ],
)  # fmt: skip
def test_a_bad_toml_world_names_line_and_field(
    change: tuple[str, str], needle: str, occurrence: int, field: str, reason: str
) -> None:
    assert change[0] in TINY
    text = TINY.replace(change[0], change[1], 1)
    with pytest.raises(WorldFileError) as e:
        parse_world(text, "toml", "my.toml")
    err = e.value
    assert (err.source, err.field) == ("my.toml", field), str(err)
    assert err.line == _line_of(text, needle, occurrence), str(err)
    assert reason in err.reason
    assert str(err).startswith(f"my.toml, line {err.line}: {field}: ")


def test_a_bad_json_world_names_line_and_field() -> None:
    data = json.loads((DATA / "tiny.json").read_text())
    data["nodes"][3]["y"] = "north"
    text = json.dumps(data, indent=2)
    with pytest.raises(WorldFileError) as e:
        parse_world(text, "json", "w.json")
    assert e.value.field == "nodes.3.y"
    assert e.value.line == _line_of(text, '"north"')
    data["nodes"][3]["y"] = 1.0
    data["battery_size"] = 90
    text = json.dumps(data, indent=2)
    with pytest.raises(WorldFileError, match="unknown key") as e:
        parse_world(text, "json", "w.json")
    assert (e.value.field, e.value.line) == ("battery_size", _line_of(text, "battery_size"))


def test_syntax_errors_name_the_line() -> None:
    with pytest.raises(WorldFileError, match=r"w.toml, line 3: invalid TOML"):
        parse_world('name = "x"\n\nbattery = = 3\n', "toml", "w.toml")
    with pytest.raises(WorldFileError, match=r"w.json, line 2: invalid JSON"):
        parse_world('{"name": "x",\n  battery: 3}', "json", "w.json")


def test_read_world_names_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(WorldFileError, match="no such file"):
        read_world(tmp_path / "nowhere.toml")
    with pytest.raises(WorldFileError, match="a directory"):
        read_world(tmp_path)


def test_a_layout_config_must_match_its_counts() -> None:
    cfg = read_world(DATA / "tiny.toml").config.model_dump()
    with pytest.raises(ValueError, match=r"n_customers \(5\) must match the layout's 4"):
        WorldConfig.model_validate({**cfg, "n_customers": 5})
    with pytest.raises(ValueError, match="not with a layout"):
        WorldConfig.model_validate({**cfg, "resample_unreachable": True})


def test_the_rover_and_delivery_presets_are_world_files() -> None:
    from sim.presets import preset, preset_names
    from sim.world import unreachable_customers

    assert {"rover", "delivery"} <= set(preset_names())
    rover, delivery = preset("rover").world, preset("delivery").world
    assert (rover.n_vehicles, rover.n_customers, rover.n_chargers) == (1, 6, 1)
    assert (delivery.n_vehicles, delivery.n_customers, delivery.n_chargers) == (4, 40, 4)
    w = generate_world(rover, 0)
    np.testing.assert_array_equal(w.positions[-1], w.positions[0])  # charging at the base only
    assert w.alpha_lo[1, 2] == 0.4 and w.v_limit[2, 1] == 2.0  # the fixed ridge-crater edge
    for cfg in (rover, delivery):
        assert unreachable_customers(generate_world(cfg, 0)) == ()


def test_grid_size_of_a_layout_world_is_its_extent() -> None:
    assert read_world(DATA / "tiny.toml").config.grid_size == 95.0  # node d at (95, 90)
    assert read_world(DATA / "tiny.evrp").config.grid_size == 80.0  # scale 1 m per unit
