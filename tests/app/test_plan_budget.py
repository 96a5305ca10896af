"""POST /plan's soft budget (plan_work_s) answers with the best plan so far, before the hard
limit (plan_timeout_s) kills the planner.

The app runs in-process without its lifespan (no database or cluster: /plan needs neither),
with a real planner pool: a forkserver and one planner process per plan. Its figures under
load are bench/bench_plan.py's (docs/benchmarks.md, section *plan*).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
from starlette.testclient import TestClient

from app.main import create_app
from app.plan_worker import PlanPool
from app.settings import Settings
from tests.app.plan_bodies import plan_graph

WORK_S, TIMEOUT_S = 1.0, 10.0
# Longer than WORK_S on any machine: two exact searches of ~0.5 s each, then an improvement
# given 10^8 labels; before DM1 looked at the deadline its re-solves ran on as cut searches
# (beams), and the plan was a 503 at the hard limit
SLOW = {
    **plan_graph(25, fleet_size=2, time_limit=2000.0),
    "settings": {"improvement_budget": 10**8},
}


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    settings = Settings(startup_tasks=False, plan_work_s=WORK_S, plan_timeout_s=TIMEOUT_S)
    app = create_app(settings)
    pool = app.state.plan_pool = PlanPool(settings)
    pool.start()  # the forkserver, with the planner preloaded, as the lifespan starts it
    try:
        yield TestClient(app, base_url="http://testserver/api/v1")
    finally:
        pool.stop_all()


def test_a_plan_past_the_soft_budget_returns_its_best_plan_so_far(client) -> None:
    t0 = time.monotonic()
    r = client.post("/plan", json=SLOW)
    took = time.monotonic() - t0
    assert r.status_code == 200, r.text
    out = r.json()
    assert out["optimal"] is False and out["bound"] == "seconds"
    assert all(p["feasible"] for p in out["plans"]) and out["n_served"] >= 1
    # within the soft budget and a margin for the search at the deadline to end (its beam)
    # and for a loaded machine: well before the hard limit
    assert took < WORK_S + 4.0 < TIMEOUT_S, took


def test_a_plan_within_the_soft_budget_is_optimal(client) -> None:
    r = client.post("/plan", json=plan_graph(5))
    assert r.status_code == 200, r.text
    assert r.json()["optimal"] is True and r.json()["bound"] is None
