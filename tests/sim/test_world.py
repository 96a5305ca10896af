"""World generation: the paper's ranges, symmetry, determinism, validation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydantic import ValidationError

from planners.reach import unservable_customers
from sim.config import RunConfig
from sim.world import (
    NodeKind,
    World,
    WorldConfig,
    generate_world,
    planning_problem,
    unreachable_customers,
)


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


# -- resample_unreachable: worlds conditioned on every customer reachable under the priors --

# The small preset's world: seed 0 needs no redraw, seed 3 leaves customer 1 beyond reach.
SMALL = WorldConfig(n_customers=6, n_chargers=1, grid_size=120.0, time_limit=60.0)


def _reachable(config: WorldConfig) -> WorldConfig:
    return config.model_copy(update={"resample_unreachable": True})


def _same_world(a: World, b: World) -> bool:
    arrays = ("positions", "alpha_lo", "alpha_hi", "v_limit")
    return a.kinds == b.kinds and all(np.array_equal(getattr(a, f), getattr(b, f)) for f in arrays)


def _stream_draw(config: WorldConfig, entropy: list[int]) -> tuple[np.ndarray, ...]:
    """The layout as the generator draws it from ``entropy``: positions, α pair, V_max."""
    rng = np.random.default_rng(entropy)
    n = 1 + config.n_customers + config.n_chargers
    positions = rng.uniform(0.0, config.grid_size, size=(n, 2))
    pair = np.sort(rng.uniform(config.alpha_min, config.alpha_max, size=(2, n, n)), axis=0)
    v = rng.uniform(config.v_min, config.v_max, size=(n, n))
    return positions, pair[0], pair[1], v


def _matches_stream(world: World, entropy: list[int]) -> bool:
    positions, lo, hi, v = _stream_draw(world.config, entropy)
    up = np.triu_indices(world.n_nodes, 1)
    return (
        np.array_equal(world.positions, positions)
        and np.array_equal(world.alpha_lo[up], lo[up])
        and np.array_equal(world.alpha_hi[up], hi[up])
        and np.array_equal(world.v_limit[up], v[up])
    )


def test_default_worlds_are_the_unconditioned_draw_of_stream_seed_0() -> None:
    for seed in (0, 3, 11):
        world = generate_world(WorldConfig(), seed)
        assert world.draw == 0 and _matches_stream(world, [seed, 0])
        assert unreachable_customers(world)  # paper worlds keep customers beyond reach
        explicit = generate_world(WorldConfig(resample_unreachable=False), seed)
        assert _same_world(world, explicit) and explicit.draw == 0


def test_unreachable_customers_is_the_routers_unservable_set_on_the_priors() -> None:
    # energy prior α_max·(d + 6 m) = 0.5·(d + 6): a round trip from a full battery covers
    # d ≤ 94 m; a customer farther than 94 m from the depot and every charger is out of reach
    for seed in range(5):
        world = generate_world(WorldConfig(), seed)
        out = unreachable_customers(world)
        assert out == unservable_customers(planning_problem(world))
        d = world.distances
        hubs = [0, *world.nodes_of(NodeKind.CHARGER)]
        for c in world.nodes_of(NodeKind.CUSTOMER):
            if d[0, c] <= 94.0:
                assert c not in out
            if d[c, hubs].min() > 94.0:
                assert c in out


def test_planning_problem_is_still_importable_from_the_engine() -> None:
    from sim.engine import planning_problem as from_engine

    assert from_engine is planning_problem


def test_resample_unreachable_leaves_every_customer_reachable() -> None:
    redrawn = 0
    for seed in range(10):
        world = generate_world(_reachable(SMALL), seed)
        assert unreachable_customers(world) == ()
        redrawn += world.draw > 0
    assert redrawn >= 3  # seeds 3, 5, 6, 8, 9 needed a redraw when measured
    world = generate_world(_reachable(WorldConfig()), 0)  # paper: every world is redrawn
    assert world.draw > 0 and unreachable_customers(world) == ()


def test_a_seed_whose_first_draw_is_fine_gives_the_identical_world() -> None:
    plain = generate_world(SMALL, 0)
    assert unreachable_customers(plain) == ()
    conditioned = generate_world(_reachable(SMALL), 0)
    assert conditioned.draw == 0 and _same_world(conditioned, plain)
    assert conditioned.seed == plain.seed
    np.testing.assert_array_equal(conditioned.alpha_for_day(2), plain.alpha_for_day(2))


def test_a_redrawn_world_is_deterministic_and_from_stream_seed_0_draw() -> None:
    plain = generate_world(SMALL, 3)
    assert unreachable_customers(plain)
    a, b = generate_world(_reachable(SMALL), 3), generate_world(_reachable(SMALL), 3)
    assert a.draw > 0 and a.draw == b.draw and _same_world(a, b)
    assert not np.allclose(a.positions, plain.positions)
    assert _matches_stream(a, [3, 0, a.draw])
    for m in (a.positions, a.alpha_lo, a.alpha_hi, a.v_limit):
        assert not m.flags.writeable
    # the earlier draws all left someone out of reach
    for k in range(1, a.draw):
        earlier = generate_world(SMALL.model_copy(update={"resample_attempts": k}), 3)
        assert earlier.draw == 0  # the option off ignores the cap
        with pytest.raises(ValueError, match=f"in {k} draws for seed 3"):
            generate_world(_reachable(SMALL).model_copy(update={"resample_attempts": k}), 3)


def test_the_cap_raises_a_clear_error_naming_the_field() -> None:
    # no layout works: a round trip costs at least 2 × 0.5 × 6 m = 6 SOC against a battery of 5
    cfg = WorldConfig(n_customers=3, battery=5.0, resample_unreachable=True, resample_attempts=7)
    msg = r"world\.resample_unreachable: no layout .* in 7 draws for seed 2; raise .*resample_att"
    with pytest.raises(ValueError, match=msg):
        generate_world(cfg, 2)
    assert unreachable_customers(generate_world(WorldConfig(n_customers=3, battery=5.0), 2))


def test_resample_fields_validate_and_override() -> None:
    assert WorldConfig().resample_unreachable is False
    with pytest.raises(ValidationError, match="resample_unreachable"):
        WorldConfig(resample_unreachable="maybe")
    with pytest.raises(ValidationError, match="resample_unreachable"):
        WorldConfig(resample_unreachable=[True])
    with pytest.raises(ValidationError, match="resample_attempts"):
        WorldConfig(resample_attempts=0)
    with pytest.raises(ValidationError, match="resample_attempts"):
        WorldConfig(resample_attempts="many")
    cfg = RunConfig().with_overrides(world={"resample_unreachable": True})
    assert cfg.world.resample_unreachable and cfg.world.n_customers == 20
    with pytest.raises(ValidationError, match=r"world\.resample_unreachable"):
        RunConfig().with_overrides(world={"resample_unreachable": "maybe"})
