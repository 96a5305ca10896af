"""World generation: the paper's ranges, symmetry, determinism, validation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from sim.world import NodeKind, WorldConfig, generate_world


def test_paper_world_has_the_papers_nodes_and_ranges() -> None:
    world = generate_world(WorldConfig(), seed=0)
    assert world.n_nodes == 23
    assert world.kinds[0] is NodeKind.DEPOT
    assert world.nodes_of(NodeKind.CUSTOMER) == list(range(1, 21))
    assert world.nodes_of(NodeKind.CHARGER) == [21, 22]
    off = ~np.eye(world.n_nodes, dtype=bool)
    assert np.all(world.alpha_lo[off] < world.alpha_hi[off])
    assert world.alpha_lo[off].min() >= 0.2 and world.alpha_hi[off].max() <= 0.5
    assert world.v_limit[off].min() >= 3.0 and world.v_limit[off].max() <= 10.0
    for m in (world.alpha_lo, world.alpha_hi, world.v_limit):
        np.testing.assert_array_equal(m, m.T)


def test_daily_alpha_is_within_range_deterministic_and_changes_by_day() -> None:
    world = generate_world(WorldConfig(), seed=3)
    a1, a1_again, a2 = world.alpha_for_day(1), world.alpha_for_day(1), world.alpha_for_day(2)
    np.testing.assert_array_equal(a1, a1_again)
    np.testing.assert_array_equal(a1, a1.T)
    off = ~np.eye(world.n_nodes, dtype=bool)
    assert np.all((a1[off] >= world.alpha_lo[off]) & (a1[off] <= world.alpha_hi[off]))
    assert not np.allclose(a1[off], a2[off])


def test_same_seed_same_world_other_seed_other_world() -> None:
    a, b, c = (generate_world(WorldConfig(), s) for s in (7, 7, 8))
    np.testing.assert_array_equal(a.positions, b.positions)
    assert not np.allclose(a.positions, c.positions)


def test_priors_cover_the_worst_straight_line_energy() -> None:
    world = generate_world(WorldConfig(), seed=0)
    t_lo, t_hi, e_lo, e_hi = world.prior_bounds()
    assert np.all(e_hi >= world.alpha_hi * world.distances)
    # ... plus the path allowance for turning while moving (measured extra path ≤ 4.9 m)
    off = ~np.eye(world.n_nodes, dtype=bool)
    assert np.all(e_hi[off] >= world.alpha_hi[off] * (world.distances[off] + 4.9))
    assert np.all(t_lo == 0) and np.all(e_lo == 0)
    assert np.all(np.diag(t_hi) == 0) and np.all(np.diag(e_hi) == 0)


def test_invalid_config_names_the_field() -> None:
    with pytest.raises(ValidationError, match="n_customers"):
        WorldConfig(n_customers=0)
    with pytest.raises(ValidationError, match="alpha_min"):
        WorldConfig(alpha_min=0.6, alpha_max=0.5)
    with pytest.raises(ValidationError, match="unknown_key"):
        WorldConfig.model_validate({"unknown_key": 1})
    with pytest.raises(ValidationError, match=r"battery\n.*less than or equal to 100"):
        WorldConfig(battery=150.0)  # SOC is in [0, 100]: Level 0 would reject SOC_ref > 100
    assert WorldConfig(battery=100.0).battery == 100.0


def test_config_loads_from_json_and_toml(tmp_path) -> None:
    (tmp_path / "w.json").write_text(json.dumps({"grid_size": 50, "n_customers": 5}))
    (tmp_path / "w.toml").write_text("grid_size = 50\nn_customers = 5\n")
    a = WorldConfig.from_file(tmp_path / "w.json")
    b = WorldConfig.from_file(tmp_path / "w.toml")
    assert a == b and a.grid_size == 50
    with pytest.raises(ValueError, match=r"must be \.json or \.toml"):
        WorldConfig.from_file(tmp_path / "w.yaml")


def test_time_prior_covers_the_bang_bang_minimum_plus_a_full_turn() -> None:
    # d / V + V / a is the minimum time of a straight edge at a = 5 m/s²; a turn on the spot
    # by π at π/2 rad/s costs 2 s more; the prior d / V_max,ij + 4 s must cover both
    world = generate_world(WorldConfig(), seed=2)
    _, t_hi, _, _ = world.prior_bounds()
    d, v = world.distances, world.v_limit
    off = ~np.eye(world.n_nodes, dtype=bool)
    worst = d / v + v / 5.0 + 2.0
    assert np.all(t_hi[off] >= worst[off])
    fixed = generate_world(WorldConfig(time_prior_speed=3.0), seed=2).prior_bounds()[1]
    np.testing.assert_allclose(fixed[off], d[off] / 3.0 + 4.0)
