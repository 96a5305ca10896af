"""The history written for a real engine day restores the learning state exactly."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import func, select

from app.db import store
from app.db.migrate import upgrade
from app.db.models import DayRow, EdgeObservationRow, PlanRow, RunRow, TraceRow, WorldRow
from app.db.session import make_engine, make_session_factory
from app.runner import _bounds_rows, restore_history
from sim.config import RunConfig
from sim.engine import Engine

SMALL = {"n_customers": 4, "n_chargers": 1, "grid_size": 100.0, "time_limit": 300.0}


@pytest.fixture(scope="module", params=[False, True], ids=["undirected", "directed"])
def stored(tmp_path_factory, request):
    """Two real engine days, each written in one transaction (SA1 edges undirected, then
    directed: R_ij and R_ji learned apart, stored apart)."""
    url = f"sqlite:///{tmp_path_factory.mktemp('store') / 'h.db'}"
    upgrade(url)
    factory = make_session_factory(make_engine(url))
    cfg = RunConfig(
        days=2, seed=1, world=SMALL, focus_edge=(0, 1), level1={"directed": request.param}
    )
    with factory.begin() as s:
        w = WorldRow(key="k", seed=1, config={}, n_nodes=6, positions=[], kinds=[])
        s.add(w)
        s.flush()
        run = RunRow(
            world_id=w.id,
            status="running",
            preset="small",
            seed=1,
            p_e=0.95,
            replan="never",
            config=cfg.model_dump(mode="json"),
            last_day=2,
        )
        s.add(run)
        s.flush()
        run_id = run.id
    engine = Engine(cfg)
    for day in (1, 2):
        res = engine.run_day(day)
        with factory.begin() as s:
            store.store_day(s, run_id, res, _bounds_rows(engine, day), 0.0, request.param)
    return factory, run_id, engine


def test_every_day_is_stored(stored) -> None:
    factory, run_id, _ = stored
    with factory() as s:
        assert list(s.scalars(select(DayRow.day).where(DayRow.run_id == run_id))) == [1, 2]
        n_plans = s.scalar(select(func.count()).select_from(PlanRow))
        assert n_plans >= 4  # a day-start plan per vehicle and day
        tr = s.scalar(select(TraceRow).where(TraceRow.day == 1, TraceRow.vehicle == 0))
        cols = store.unpack_trace(tr.data)
        assert set(cols) == set(store.TRACE_FIELDS)
        assert len(cols["t"]) == tr.n_steps > 10


def test_stored_observations_are_the_engines(stored) -> None:
    factory, run_id, engine = stored
    with factory() as s:
        rows = store.observations(s, run_id)
    mine = sorted((o.day, o.vehicle, o.i, o.j, o.time, o.energy) for o in rows)
    theirs = sorted(
        (d, v, rec.i, rec.j, t, e)
        for rec in engine.edges.values()
        for d, v, t, e in rec.observations
    )
    assert mine == theirs


def test_restored_history_gives_the_same_models(stored) -> None:
    factory, run_id, engine = stored
    with factory() as s:
        obs = store.observations(s, run_id)
        trs = store.traces(s, run_id)
    fresh = Engine(engine.config)
    n = restore_history(fresh, obs, trs)
    assert n == len(obs) > 0
    a, b = engine.sa1.model(), fresh.sa1.model()
    for name in ("time_lo", "time_hi", "energy_lo", "energy_hi", "counts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    # SA0's α̂ replayed from the stored traces, per vehicle and directed edge
    n_nodes = engine.world.n_nodes
    pairs = [(i, j) for i in range(n_nodes) for j in range(n_nodes) if i != j]
    learned = 0
    for old, new in zip(engine.agents, fresh.agents, strict=True):
        for e in pairs:
            assert new.sa0.measured(e) == pytest.approx(old.sa0.measured(e), rel=1e-12), e
            assert new.sa0.alpha_hat(e) == pytest.approx(old.sa0.alpha_hat(e), rel=1e-12), e
            learned += bool(old.sa0.measured(e))
    assert learned > 0
    # DM0's safe sets: the same trajectories per edge, up to the arrival speed the trace
    # stores as 0 (the engine declared arrival at v ≤ stop_speed)
    tol = engine.config.level0.stop_speed + 1e-9
    for old, new in zip(engine.agents, fresh.agents, strict=True):
        assert old.dm0.safe_sets.keys() == new.dm0.safe_sets.keys()
        for e, ss in old.dm0.safe_sets.items():
            rs = new.dm0.safe_sets[e]
            assert rs.length == pytest.approx(ss.length)
            assert len(rs.trajectories) == len(ss.trajectories) > 0
            for x, y in zip(ss.trajectories, rs.trajectories, strict=True):
                np.testing.assert_allclose(x.inputs, y.inputs, rtol=0, atol=1e-12)
                np.testing.assert_allclose(x.states[:-1], y.states[:-1], rtol=0, atol=1e-9)
                np.testing.assert_allclose(x.states[-1], y.states[-1], rtol=0, atol=tol)
    # hence the next day's plan is the same
    pa = engine.dm1.plan(engine.problem, a)
    pb = fresh.dm1.plan(fresh.problem, b)
    assert [p.nodes for p in pa.plans] == [p.nodes for p in pb.plans]


def test_observations_of_a_run_go_with_it(stored) -> None:
    factory, run_id, _ = stored
    with factory.begin() as s:
        s.delete(s.get(RunRow, run_id))
    with factory() as s:
        assert s.scalar(select(func.count()).select_from(EdgeObservationRow)) == 0
        assert s.scalar(select(func.count()).select_from(TraceRow)) == 0
