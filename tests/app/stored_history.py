"""A run's first engine days stored as the runner stores them: for the history tests."""

from __future__ import annotations

from sqlalchemy.orm import Session, sessionmaker

from app.db import store
from app.db.models import RunRow, WorldRow
from app.execution.history import day_bounds
from sim.config import RunConfig
from sim.engine import Engine


def store_days(factory: sessionmaker[Session], cfg: RunConfig, days: int) -> tuple[int, Engine]:
    """(run id, engine) after days 1..``days`` of ``cfg``, each stored in one transaction."""
    with factory.begin() as s:
        w = WorldRow(key="k", seed=cfg.seed, config={}, n_nodes=6, positions=[], kinds=[])
        s.add(w)
        s.flush()
        run = RunRow(
            world_id=w.id,
            status="running",
            preset="small",
            seed=cfg.seed,
            p_e=0.95,
            replan="never",
            config=cfg.model_dump(mode="json"),
            last_day=days,
        )
        s.add(run)
        s.flush()
        run_id = run.id
    engine = Engine(cfg)
    directed = engine.sa1.settings.directed
    for day in range(1, days + 1):
        res = engine.run_day(day)
        with factory.begin() as s:
            store.store_day(s, run_id, res, day_bounds(engine, day), 0.0, directed)
    return run_id, engine
