"""A run resumed from its stored history has the plan cache an uninterrupted run has, so its
next day is the uninterrupted run's to the bit (DM0's plan cache, level0.batch_cache)."""

from __future__ import annotations

import dataclasses

import numpy as np

from app.db import store
from app.db.migrate import upgrade
from app.db.session import make_engine, make_session_factory
from app.execution.history import restore_history
from sim.config import RunConfig
from sim.engine import Engine
from sim.results import plain
from tests.app.stored_history import store_days
from tests.worlds import TINY_WORLD


def _without_wall_times(day: object) -> dict:
    d = plain(day)
    d.pop("planning_s")
    return d


def test_a_resumed_run_replays_the_plan_cache_and_drives_its_next_day_the_same(
    tmp_path,
) -> None:
    cfg = RunConfig(days=3, seed=2, world=TINY_WORLD, level0={"batch_cache": True})
    uninterrupted = Engine(cfg)
    days = [uninterrupted.run_day(d) for d in (1, 2, 3)]
    cached = sum(t.batch_cached for d in days for v in d.vehicles for t in v.traversals)
    assert cached > 0  # the world repeats departures: the cache is used
    assert sum(t.batch_cached for v in days[2].vehicles for t in v.traversals) > 0

    url = f"sqlite:///{tmp_path / 'runs.db'}"
    upgrade(url)
    db = make_engine(url)
    factory = make_session_factory(db)
    try:
        run_id, first = store_days(factory, cfg, 2)
        resumed = Engine(cfg)
        with factory() as s:
            restore_history(resumed, store.observations(s, run_id), store.traces(s, run_id))
    finally:
        db.dispose()

    # the replayed departures built each vehicle's cache as the days themselves did
    assert sum(len(a.dm0.plan_cache) for a in first.agents) > 0
    for a, b in zip(first.agents, resumed.agents, strict=True):
        ca, cb = a.dm0.plan_cache, b.dm0.plan_cache
        assert len(ca) == len(cb)
        assert ca._plans.keys() == cb._plans.keys()
        for key, entries in ca._plans.items():
            for x, y in zip(entries, cb._plans[key], strict=True):
                for f in dataclasses.fields(x):
                    np.testing.assert_array_equal(getattr(x, f.name), getattr(y, f.name))
    assert _without_wall_times(resumed.run_day(3)) == _without_wall_times(days[2])
