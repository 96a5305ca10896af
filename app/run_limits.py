"""What a run may cost on this server: physically sensible ranges and an estimate of its size.

A run config can be valid for the engine and still exhaust the server: a tiny ``level0.dt``
makes every vehicle-day billions of control steps (and trace rows), a grid no vehicle can
cross in a day serves nobody. These checks run before a run is stored, so such a request is
a 422 naming the field, never a run that fails (or "succeeds") in a worker.
"""

from __future__ import annotations

import math

from app.errors import InvalidInput
from app.settings import Settings
from sim.config import RunConfig

DT_MIN, DT_MAX = 1e-3, 1.0  # [s]: below, a day is > 10^5 steps a vehicle; above, the Euler
# step of the unicycle at 10 m/s is 10 m, 50 times Level 0's 0.2 m arrival tolerance
MIN_STEPS_PER_DAY = 10  # a day shorter than this many control steps moves nobody


def run_steps(cfg: RunConfig, days: int | None = None) -> int:
    """Control steps of the whole run at most: every vehicle drives the whole day, each day
    (a vehicle stops at the time limit), one trace row per step if traces are recorded."""
    per_day = math.ceil(cfg.world.time_limit / cfg.level0.dt)
    return per_day * cfg.world.n_vehicles * (cfg.days if days is None else days)


def check_run(cfg: RunConfig, settings: Settings, days: int | None = None) -> None:
    """Raise InvalidInput naming the field if ``cfg`` (with ``days`` in total) is outside
    what makes physical sense or what this server runs."""
    dt, w = cfg.level0.dt, cfg.world
    if not DT_MIN <= dt <= DT_MAX:
        raise InvalidInput(f"must be within [{DT_MIN:g}, {DT_MAX:g}] s", "config.level0.dt")
    if w.time_limit < MIN_STEPS_PER_DAY * dt:
        raise InvalidInput(
            f"must be at least {MIN_STEPS_PER_DAY} control steps ({MIN_STEPS_PER_DAY * dt:g} s "
            f"at dt = {dt:g} s)",
            "config.world.time_limit",
        )
    if w.grid_size > w.v_max * w.time_limit:
        raise InvalidInput(
            f"{w.grid_size:g} m cannot be crossed within the daily time limit even at the top "
            f"speed (v_max × time_limit = {w.v_max * w.time_limit:g} m)",
            "config.world.grid_size",
        )
    steps = run_steps(cfg, days)
    if steps > settings.max_run_steps:
        raise InvalidInput(
            f"the run would be up to {steps:.3g} control steps (time_limit / dt × vehicles × "
            f"days); at most {settings.max_run_steps:.3g} on this server",
            "config",
        )
