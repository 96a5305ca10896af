"""POST /plan refuses a malformed graph in the request handler, before a planner process.

Each class of graph below reached the planner process before (issue 34: 4-24 s to a 422 on
a loaded server, holding one of the plan slots; a charge rate past 1e8 %/s even a 503 after
the planner ran). The app runs in-process without its lifespan, with a recording stand-in for
its planner pool: a 422 here is the handler's own, and the pool is never asked.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Awaitable, Callable, Iterator
from typing import Any

import pytest
from starlette.testclient import TestClient

from app.errors import InvalidInput
from app.main import create_app
from app.settings import Settings
from tests.app.plan_bodies import plan_graph

BODY = plan_graph(5)  # depot 0, customers 1-5, charger 6; edges (i, j) with i < j, row by row
N = len(BODY["nodes"])


class RecordingPool:
    """In place of app.plan_worker.PlanPool: records each plan it is asked for."""

    def __init__(self) -> None:
        self.asked: list[dict[str, Any]] = []

    async def run(
        self,
        body: dict[str, Any],
        level1: dict[str, Any],
        is_disconnected: Callable[[], Awaitable[bool]],
    ) -> dict[str, Any]:
        self.asked.append(body)
        raise InvalidInput("the planner pool was asked", "pool")


@pytest.fixture(scope="module")
def app() -> Iterator[tuple[TestClient, RecordingPool]]:
    application = create_app(Settings(startup_tasks=False))
    pool = RecordingPool()
    application.state.plan_pool = pool
    # no `with`: no lifespan, so no database, cluster or planner processes are started
    yield TestClient(application, base_url="http://testserver/api/v1"), pool


def edited(change: Callable[[dict[str, Any]], object]) -> dict[str, Any]:
    body = copy.deepcopy(BODY)
    change(body)
    return body


def edge_index(i: int, j: int) -> int:
    return next(k for k, e in enumerate(BODY["edges"]) if (e["i"], e["j"]) == (i, j))


CASES = [
    pytest.param(
        edited(lambda b: b["edges"][3].update(j=99)), "edges.3.j", "no node 99", id="unknown-j"
    ),
    pytest.param(
        edited(lambda b: b["edges"][0].update(i=N)), "edges.0.i", f"no node {N}", id="unknown-i"
    ),
    pytest.param(
        edited(lambda b: b["edges"][2].update(j=b["edges"][2]["i"])),
        "edges.2.j",
        "to itself",
        id="self-loop",
    ),
    pytest.param(
        edited(lambda b: b["edges"].append(dict(b["edges"][4]))),
        f"edges.{len(BODY['edges'])}",
        "given twice (first as edges.4)",
        id="duplicate",
    ),
    pytest.param(
        edited(lambda b: b["edges"].append({**b["edges"][4], "i": 3, "j": 0})),
        f"edges.{len(BODY['edges'])}",
        "edge (0, 3) is given twice",
        id="duplicate-reversed",
    ),
    pytest.param(
        edited(lambda b: b["edges"].pop(edge_index(2, 4))),
        "edges",
        "missing edge (2, 4)",
        id="missing-edge",
    ),
    pytest.param(
        edited(lambda b: b["edges"].pop()), "edges", f"missing edge ({N - 2}, {N - 1})", id="last"
    ),
    pytest.param(
        {**BODY, "directed": True},
        "edges",
        "missing edge (1, 0): every ordered pair",
        id="directed-one-way",
    ),
    pytest.param({**BODY, "edges": []}, "edges", "missing edge (0, 1)", id="no-edges"),
    pytest.param(
        edited(lambda b: b["nodes"].__setitem__(0, {"kind": "customer"})),
        "nodes",
        "no depot",
        id="no-depot",
    ),
    pytest.param(
        edited(lambda b: b["nodes"].__setitem__(6, {"kind": "depot"})),
        "nodes.6.kind",
        "a second depot (the first is nodes.0)",
        id="two-depots",
    ),
    pytest.param({**BODY, "reserve": 100.0}, "reserve", "below the battery (100)", id="reserve"),
    pytest.param(
        {**BODY, "battery": 20.0, "reserve": 30.0}, "reserve", "below the battery", id="reserve2"
    ),
    pytest.param(
        {**BODY, "charge_rate": 1e8}, "charge_rate", "less than or equal to 1000", id="charge-rate"
    ),
    # the schema's own, as before: negative, out-of-order bounds
    pytest.param(
        edited(lambda b: b["edges"][1].update(time=-1.0)),
        "edges.1.time",
        "greater than or equal to 0",
        id="negative-time",
    ),
    pytest.param(
        edited(lambda b: b["edges"][1].update(energy=-0.5)),
        "edges.1.energy",
        "greater than or equal to 0",
        id="negative-energy",
    ),
    pytest.param(
        edited(lambda b: b["edges"][1].update(time_lo=1e6)),
        "edges.1",
        "time_lo",
        id="bounds-out-of-order",
    ),
]


@pytest.mark.parametrize(("body", "field", "reason"), CASES)
def test_a_malformed_graph_is_a_422_from_the_handler(app, body, field, reason) -> None:
    client, pool = app
    before = len(pool.asked)
    r = client.post("/plan", json=body)
    assert r.status_code == 422, r.text
    err = r.json()["errors"][0]
    assert err["field"] == field, err
    assert reason in err["reason"], err
    assert r.json()["detail"] == f"{field}: {err['reason']}"
    assert len(pool.asked) == before  # refused before any planner process


def test_non_finite_weights_are_422s_from_the_schema(app) -> None:
    client, pool = app
    before = len(pool.asked)
    raw = json.dumps({**BODY, "edges": [{"i": 0, "j": 1, "time": 1, "energy": 1}]})
    for bad in ("NaN", "Infinity", "-Infinity"):
        text = raw.replace('"time": 1,', f'"time": {bad},')
        r = client.post("/plan", content=text, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["field"] == "edges.0.time"
    assert len(pool.asked) == before


def test_many_nodes_without_their_edges_cost_no_matrix(app) -> None:
    """5000 chargers and no edges: the first missing pair is named without building the two
    5000 × 5000 matrices (400 MB) of ProblemData."""
    client, pool = app
    before = len(pool.asked)
    body = {**BODY, "nodes": BODY["nodes"] + [{"kind": "charger"}] * 5000}
    r = client.post("/plan", json=body)
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["reason"].startswith(f"missing edge (0, {N})")
    assert len(pool.asked) == before


def test_a_well_formed_graph_goes_to_the_planner_pool(app) -> None:
    client, pool = app
    before = len(pool.asked)
    for body in (BODY, {**BODY, "edges": [{**e, "i": e["j"], "j": e["i"]} for e in BODY["edges"]]}):
        r = client.post("/plan", json=body)
        assert r.json()["errors"][0]["field"] == "pool", r.text  # the stand-in's answer
    directed = {
        **BODY,
        "directed": True,
        "edges": BODY["edges"] + [{**e, "i": e["j"], "j": e["i"]} for e in BODY["edges"]],
    }
    assert client.post("/plan", json=directed).json()["errors"][0]["field"] == "pool"
    assert len(pool.asked) == before + 3
