"""RunConfig: overrides and files; every bad value is an error naming its field."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from sim.config import RunConfig, validation_message
from sim.presets import preset


def _error(**changes: object) -> str:
    try:
        RunConfig().with_overrides(**changes)
    except ValidationError as e:
        return validation_message(e)
    except ValueError as e:  # not a ValidationError: still 'field: reason'
        return str(e)
    raise AssertionError(f"accepted {changes}")


@pytest.mark.parametrize("world", [5, "ab", [1, 2]])
def test_world_must_be_a_mapping(world: object) -> None:
    assert _error(world=world).startswith("world: must be a table/object of WorldConfig fields")


def test_a_world_file_key_that_is_not_a_table_names_world(tmp_path) -> None:
    (tmp_path / "c.toml").write_text("world = 5\n")
    with pytest.raises(ValueError, match=r"^world: must be a table"):
        RunConfig.from_file(tmp_path / "c.toml")


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"world": {"battery": float("inf")}}, "world.battery"),
        ({"world": {"charge_rate": float("nan")}}, "world.charge_rate"),
        ({"world": {"grid_size": float("inf")}}, "world.grid_size"),
        ({"world": {"alpha_max": float("inf")}}, "world.alpha_max"),
        ({"world": {"time_limit": float("inf")}}, "world.time_limit"),
        ({"world": {"reserve": float("nan")}}, "world.reserve"),
        ({"level0": {"horizon": 10, "dt": float("inf")}}, "level0.dt"),
        ({"level1": {"soc_threshold": float("inf")}}, "level1.soc_threshold"),
        ({"p_e": float("nan")}, "p_e"),
    ],
)
def test_inf_and_nan_are_rejected_naming_the_field(changes: dict, field: str) -> None:
    assert _error(**changes) == f"{field}: Input should be a finite number"


def test_toml_inf_is_rejected(tmp_path) -> None:
    # TOML has inf and nan literals; they must not reach the run
    (tmp_path / "c.toml").write_text("[world]\ntime_limit = inf\n")
    with pytest.raises(ValidationError, match=r"world\.time_limit\n.*finite number"):
        RunConfig.from_file(tmp_path / "c.toml")


def test_grid_size_has_a_documented_minimum() -> None:
    assert _error(world={"grid_size": 0.001}) == (
        "world.grid_size: Input should be greater than or equal to 10"
    )
    assert RunConfig().with_overrides(world={"grid_size": 10.0}).world.grid_size == 10.0


def test_unknown_ipopt_options_are_rejected_at_config_time() -> None:
    assert _error(level0={"ipopt_options": {"x": 1}}) == (
        "level0.ipopt_options: IPOPT rejects x = 1: No such IPOPT option: x"
    )


def test_focus_edge_defaults_to_the_depot_and_the_last_customer() -> None:
    paper = preset("paper")
    assert paper.focus_edge == (0, 20)  # the paper's Fig. 5 edge, as before
    assert paper.model_dump(mode="json")["focus_edge"] == [0, 20]  # stored resolved
    # a smaller world needs no focus_edge of its own
    assert paper.with_overrides(world={"n_customers": 5}).focus_edge == (0, 5)
    assert RunConfig(world={"n_customers": 3}).focus_edge == (0, 3)
    assert RunConfig(focus_edge=None).focus_edge == (0, 20)
    # an explicit edge is kept through world overrides, and still checked
    mine = paper.with_overrides(focus_edge=(2, 1))
    assert mine.with_overrides(world={"n_customers": 5}).focus_edge == (2, 1)
    assert mine.with_overrides(focus_edge=None, world={"n_customers": 5}).focus_edge == (0, 5)
    assert _error(world={"n_customers": 5}, focus_edge=(0, 20)) == (
        "focus_edge: (0, 20) is not an edge of the 8-node world"
    )
    # a stored config (resolved) loads back to the same config
    assert RunConfig.model_validate(paper.model_dump(mode="json")) == paper
