"""Named run presets. ``paper`` is Sec. V-VI of the paper with our calibrated choices.

The calibrated values live in the defaults of :class:`sim.world.WorldConfig` and
:class:`sim.config.RunConfig` (documented in docs/world.md and docs/engine.md), so the
``paper`` preset is the default configuration; other presets are overrides of it. The
scenarios of the paper's introduction (``rover``, ``delivery``) are world files shipped in
the package (``sim/worlds/data/``, docs/world.md *Presets from world files*).
"""

from __future__ import annotations

from functools import cache
from importlib.resources import files
from typing import Any

from sim.config import RunConfig
from sim.worlds import parse_world

_PRESETS: dict[str, dict[str, Any]] = {
    # The paper's experiment: 20 customers, 2 chargers, M = 2, 20 days, P_E = 0.95.
    "paper": {},
    # A small world for smoke tests and quick looks: 6 customers, 1 charger, 3 days. Grid
    # and limit scaled down with it, so that both vehicles work and the count can rise (on
    # the paper's 225 m / 160 s most of the 6 lie out of reach of the priors); seed 0 serves
    # 4 customers on days 1-2 and 5 on day 3 (eq. (pe) needs two samples per edge).
    "small": {
        "days": 3,
        "world": {"n_customers": 6, "n_chargers": 1, "grid_size": 120.0, "time_limit": 60.0},
        "focus_edge": (0, 3),  # driven every day on seed 0 ((0, 1): once in 3 days)
    },
}
# presets whose world is a file of sim/worlds/data, with the run's own overrides
_WORLD_FILE_PRESETS: dict[str, dict[str, Any]] = {
    "rover": {"days": 20},
    "delivery": {"days": 20},
}


def preset_names() -> list[str]:
    return sorted([*_PRESETS, *_WORLD_FILE_PRESETS])


def preset(name: str) -> RunConfig:
    """The named preset as a validated :class:`RunConfig`."""
    if name in _WORLD_FILE_PRESETS:
        return RunConfig().with_overrides(world=_world_file(name), **_WORLD_FILE_PRESETS[name])
    if name not in _PRESETS:
        raise ValueError(f"preset: unknown {name!r}; choose one of {', '.join(preset_names())}")
    return RunConfig().with_overrides(**_PRESETS[name])


@cache
def _world_file(name: str) -> dict[str, Any]:
    """The world of the packaged file ``sim/worlds/data/<name>.toml`` (read once)."""
    text = files("sim.worlds").joinpath("data", f"{name}.toml").read_text()
    return parse_world(text, "toml", f"{name}.toml").config.model_dump()
