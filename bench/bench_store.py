"""The store's share of a run: each day's rows written as the run worker writes them.

Run: .venv/bin/python -m bench.bench_store [DAYS]   (section `store`)

A `paper` run (P_E 0.95, traces recorded) goes day by day through an ``Engine`` in this
process, as ``app.execution.runner`` drives it; after each day its rows (``store.store_day``: the
day, vehicle-days, plans and stops, traces as one compressed npz blob per vehicle-day with the
traversals as JSON, edge observations and bounds, events, Level 0's record) are written in
one transaction to a fresh SQLite file (WAL), as the runner does. Reported: the CPU of the
days and of the writes, the store's share, and the bytes per day by table.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from sqlalchemy import text

from app.db import store
from app.db.migrate import upgrade
from app.db.models import RunRow, WorldRow
from app.db.session import make_engine, make_session_factory
from app.execution.history import day_bounds
from bench._report import machine_line, write_section
from sim.engine import Engine
from sim.presets import preset
from sim.quality import day_quality_of


def main(days: int = 20) -> None:
    cfg = preset("paper").with_overrides(days=days)
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'h.db'}"
        upgrade(url)
        db = make_engine(url)
        factory = make_session_factory(db)
        with factory.begin() as s:
            w = WorldRow(key="bench", seed=cfg.seed, config={}, n_nodes=0, positions=[], kinds=[])
            s.add(w)
            s.flush()
            r = RunRow(world_id=w.id, preset="paper", seed=cfg.seed, p_e=cfg.p_e,
                       replan=cfg.replan, config={}, last_day=days)  # fmt: skip
            s.add(r)
            s.flush()
            run_id = r.id
        engine = Engine(cfg)
        sim_cpu = store_cpu = 0.0
        for day in range(1, days + 1):
            t0 = time.process_time()
            result = engine.run_day(day)
            t1 = time.process_time()
            quality = day_quality_of(result, cfg)
            with factory.begin() as s:
                bounds = day_bounds(engine, day)
                directed = engine.sa1.settings.directed
                store.store_day(s, run_id, result, bounds, 0.0, directed, quality)
            store_cpu += time.process_time() - t1
            sim_cpu += t1 - t0
        with db.connect() as c:
            sizes = {
                t: c.execute(text(f"SELECT SUM(pgsize) FROM dbstat WHERE name = '{t}'")).scalar()
                for t in ("days", "vehicle_days", "plans", "plan_stops", "traces",
                          "edge_observations", "edge_bounds", "events")
            }  # fmt: skip
        db.dispose()
    share = store_cpu / (sim_cpu + store_cpu)
    lines = [
        "## The store's share of a run (bench/bench_store.py)",
        "",
        machine_line(),
        "",
        f"A `paper` run, P_E 0.95, {days} days, traces recorded, day by day in one process; "
        "each day's rows written in one transaction to a fresh SQLite file (WAL), as the run "
        f"worker writes them. Days: {sim_cpu:.1f} s CPU; writes: {store_cpu:.2f} s CPU, "
        f"**{100 * share:.1f} %** of the run's CPU ({1e3 * store_cpu / days:.0f} ms a day).",
        "",
        "| table | kB per day |",
        "|---|---|",
        *(f"| {t} | {(b or 0) / 1e3 / days:.0f} |" for t, b in sizes.items()),
    ]
    text_ = "\n".join(lines)
    print(text_)
    write_section("store", text_)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:2]))
