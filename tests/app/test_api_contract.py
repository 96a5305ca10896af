"""API contract tests in-process (FastAPI's TestClient, the ``app_server`` fixture), on SQLite
and on PostgreSQL: validation errors name their field, unknown ids are 404s, the pagination,
the Level-1-only /plan, the presets and the OpenAPI document. The end-to-end behaviour (real
uvicorn, runs across worker deaths, signals, streams) stays in tests/app/test_api.py.
"""

from __future__ import annotations

import json

import pytest

from tests.app.conftest import finished, finished_run, wait_for
from tests.app.plan_bodies import plan_graph
from tests.worlds import TINY_RUN

SMALL = {**TINY_RUN, "days": 3}


@pytest.fixture(scope="module")
def first_run(app_server):
    return finished_run(app_server, SMALL)


def test_config_overrides_any_field_and_top_level_fields_win(app_server) -> None:
    with app_server.client() as c:
        body = {**SMALL, "days": 1, "p_e": 0.5, "config": {"p_e": 0.3, "seed": 5, "days": 9}}
        r = c.post("/runs", json=body)
        assert r.status_code == 202, r.text
        run = r.json()
        assert (run["p_e"], run["seed"], run["config"]["days"]) == (0.5, 1, 1)  # top level
        body = {"preset": "small", "config": {"p_e": 0.3, "seed": 5, "days": 1}}
        run2 = c.post("/runs", json=body).json()
        assert (run2["p_e"], run2["seed"], run2["config"]["days"]) == (0.3, 5, 1)  # config
        for rid in (run["id"], run2["id"]):
            wait_for(c, rid, finished)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"days": 0}, "days"),
        ({"p_e": 1.5}, "p_e"),
        ({"replan": "sometimes"}, "replan"),
        ({"preset": "nope"}, "preset"),
        ({"days": 100000}, "days"),
        ({"config": {"world": {"n_customers": 61}}}, "config.world.n_customers"),
        ({"config": {"world": {"n_vehicles": 0}}}, "config.world.n_vehicles"),
        ({"config": {"world": {"colour": "red"}}}, "config.world.colour"),
        # accepted before, then failed inside the worker
        ({"config": {"world": {"grid_size": 0.001}}}, "config.world.grid_size"),
        ({"config": {"world": {"battery": 150}}}, "config.world.battery"),
        ({"config": {"level0": {"ipopt_options": {"x": 1}}}}, "config.level0.ipopt_options"),
        ({"config": {"world": 5}}, "config.world"),
        ({"config": {"level0": {"batch_intervals": [3]}}}, "config.level0.batch_intervals"),
        ({"continue_from": 999999}, "continue_from"),
        ({"sneaky": 1}, "sneaky"),
    ],
)
def test_bad_run_requests_name_the_field(app_server, body, field) -> None:
    with app_server.client() as c:
        r = c.post("/runs", json=body)
    assert r.status_code == 422, r.text
    err = r.json()
    assert err["errors"][0]["field"] == field, err
    assert err["detail"].startswith(field) and err["errors"][0]["reason"]


def test_malformed_json_names_the_body_not_a_character_offset(app_server) -> None:
    with app_server.client() as c:
        r = c.post("/runs", content=b'{"days": 2,, }', headers={"content-type": "application/json"})
    assert r.status_code == 422
    (err,) = r.json()["errors"]
    assert err["field"] == "body"  # was "11", the offset of the error
    assert err["reason"].startswith("invalid JSON at character 11")
    with app_server.client() as c:
        assert c.get("/runs").status_code == 200  # nothing lost, the service still answers


def test_unknown_ids_are_404(app_server, first_run) -> None:
    rid = first_run["id"]
    with app_server.client() as c:
        for path in (
            "/runs/424242",
            "/runs/424242/days",
            f"/runs/{rid}/days/99/plans",
            f"/runs/{rid}/days/1/vehicles/7/trace",
            f"/runs/{rid}/edges/0/99",
            "/runs/424242/events",
            "/runs/424242/world",
        ):
            r = c.get(path)
            assert r.status_code == 404, path
            assert r.json()["detail"]
        assert c.post("/runs/424242/cancel").status_code == 404
        assert c.delete("/runs/424242").status_code == 404
        r = c.get(f"/runs/{rid}/days/1/vehicles/0/trace", params={"fields": "soc,colour"})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "fields"


def test_integers_beyond_64_bits_are_422(app_server, first_run) -> None:
    """Ids and counts the database cannot hold are bad input, named, not a driver error."""
    rid, big = first_run["id"], 2**63
    with app_server.client() as c:
        for path, params, field in (
            (f"/runs/{big}", {}, "run_id"),
            ("/runs", {"offset": big}, "offset"),
            (f"/runs/{rid}/days/{big}/plans", {}, "day"),
            (f"/runs/{rid}/days/1/vehicles/{big}/trace", {}, "vehicle"),
            (f"/runs/{rid}/days/1/vehicles/0/trace", {"every": big}, "every"),
            (f"/runs/{rid}/edges/0/{big}", {}, "j"),
            ("/findings", {"pe095": rid, "pe05": big}, "pe05"),
            (f"/runs/{rid}/events", {"after": big}, "after"),
        ):
            r = c.get(path, params=params)
            assert r.status_code == 422, (path, r.text)
            assert r.json()["errors"][0]["field"] == field
        for body, field in (
            ({"seed": big}, "seed"),
            ({"config": {"seed": big}}, "seed"),
            ({"continue_from": big}, "continue_from"),
        ):
            r = c.post("/runs", json=body)
            assert r.status_code == 422 and r.json()["errors"][0]["field"] == field, r.text
        # an event id past any stored one: nothing newer, the stream ends cleanly
        for last in (str(big), "9" * 5000):  # int() refuses more than 4300 digits
            r = c.get(
                f"/runs/{rid}/events", params={"follow": False}, headers={"Last-Event-ID": last}
            )
            assert r.status_code == 200 and "event:" not in r.text
        # not an id (a digit to str.isdigit(), not to int()): ignored, the stream starts over
        r = c.get(
            f"/runs/{rid}/events", params={"follow": False}, headers={"Last-Event-ID": b"\xb2"}
        )
        assert r.status_code == 200 and "event: run_started" in r.text


def test_list_runs_is_paginated(app_server, first_run) -> None:
    with app_server.client() as c:
        page = c.get("/runs", params={"limit": 1}).json()
        assert page["limit"] == 1 and len(page["items"]) == 1 and page["total"] >= 1
        ok = c.get("/runs", params={"status": "succeeded", "limit": 500}).json()
        assert all(r["status"] == "succeeded" for r in ok["items"])
        assert c.get("/runs", params={"status": "sleeping"}).status_code == 422


def test_plan_level1_alone(app_server) -> None:
    from planners.dm1 import DecisionMaker1
    from planners.problem import ProblemData

    body = plan_graph(5)
    with app_server.client() as c:
        r = c.post("/plan", json=body)
        assert r.status_code == 200, r.text
        got = r.json()
        edges = {(e["i"], e["j"]): (e["time"], e["energy"]) for e in body["edges"]}
        prob = ProblemData.from_edges(
            [n["kind"] for n in body["nodes"]], edges, fleet_size=2, time_limit=300.0
        )
        want = DecisionMaker1().plan(prob)
        assert [[s["node"] for s in p["stops"]] for p in got["plans"]] == [
            list(p.nodes) for p in want.plans
        ]
        assert got["n_served"] == want.n_served
        missing = {**body, "edges": body["edges"][1:]}
        r = c.post("/plan", json=missing)
        assert r.status_code == 422 and "missing edge" in r.json()["detail"]
        r = c.post("/plan", json={**body, "nodes": [{"kind": "customer"}] * 7})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "nodes"
        r = c.post("/plan", json=plan_graph(31))
        assert r.status_code == 422 and "at most 30 customers" in r.json()["detail"]
        # bounds instead of T̂/Ê: the upper ones are planned with
        as_bounds = {
            **body,
            "edges": [
                {
                    "i": e["i"],
                    "j": e["j"],
                    "time_lo": 0.0,
                    "time_hi": e["time"],
                    "energy_lo": 0.0,
                    "energy_hi": e["energy"],
                }
                for e in body["edges"]
            ],
        }
        r = c.post("/plan", json=as_bounds)
        assert r.status_code == 200 and r.json()["plans"] == got["plans"]
        bad = {**body, "edges": [{**body["edges"][0], "time_lo": 1e6}, *body["edges"][1:]]}
        r = c.post("/plan", json=bad)
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "edges.0"
        r = c.post("/plan", json={**body, "settings": {"charge_policy": "never"}})
        assert r.status_code == 422 and r.json()["errors"][0]["field"].startswith("settings")


def test_presets_and_openapi(app_server) -> None:
    with app_server.client() as c:
        names = [p["name"] for p in c.get("/presets").json()]
        assert {"paper", "small"} <= set(names)
        assert c.get("http://testserver/docs").status_code == 200  # outside /api/v1
        spec = c.get("http://testserver/openapi.json").json()
    assert "/api/v1/runs" in spec["paths"] and "/api/v1/plan" in spec["paths"]
    assert "/api/v1/runs/{run_id}/days/{day}/vehicles/{vehicle}/trace" in spec["paths"]


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/runs", {"preset": ""}, "preset"),
        ("/runs", {"days": True}, "days"),
        ("/runs", {"config": {"world": None}}, "config.world"),
        ("/runs", {"config": {"world": {"n_vehicles": True}}}, "config.world.n_vehicles"),
        ("/runs", {"config": {"level1": {"clustering_restarts": 10**9}}}, None),
        ("/runs", {"config": {"level0": {"dt": 1e-9}}}, "config.level0.dt"),
        ("/runs", {"config": {"world": {"grid_size": 1e308}}}, "config.world.grid_size"),
        ("/runs", {"config": {"world": {"time_limit": 1e-9}}}, "config.world.time_limit"),
        ("/runs", {"days": 365, "config": {"world": {"time_limit": 1e5}}}, "config"),
        ("/plan", {**plan_graph(3), "fleet_size": True}, "fleet_size"),
        ("/plan", {**plan_graph(3), "settings": {"clustering_restarts": 10**6}}, None),
        ("/plan", {**plan_graph(3), "settings": {"clustering_restarts": True}}, None),
    ],
)
def test_nonsense_and_resource_exhausting_configs_are_422(app_server, path, body, field) -> None:
    with app_server.client() as c:
        runs = c.get("/runs").json()["total"]
        r = c.post(path, json=body)
        assert r.status_code == 422, r.text
        err = r.json()["errors"][0]
        assert err["reason"]
        if field is not None:
            assert err["field"] == field, err
        else:
            assert "clustering_restarts" in err["field"], err
        assert c.get("/runs").json()["total"] == runs  # accepted nothing


BIG = "x" * 500_000  # issue 34: such a string came back twice, a 1 MB 422 (2 MB for IPOPT's)


@pytest.mark.parametrize(
    ("path", "body", "field", "reason"),
    [
        # the echo in sim's message (`unknown 'x…'`), cut where the API writes the body
        ("/runs", {"preset": BIG}, "preset", "; choose one of "),
        # a key of the input in the field's path
        ("/runs", {"config": {"world": {BIG: 1}}}, "config.world.x", "Extra inputs"),
        ("/runs", {"config": {BIG: 1}}, "config.x", "Extra inputs"),
        # the key in Level 0's message (IPOPT rejects <key> = 1: ...) and in the path
        ("/runs", {"config": {"level0": {"ipopt_options": {BIG: 1}}}}, "config.level0.", "IPOPT"),
        ("/plan", {**plan_graph(3), BIG: 1}, "x", "Extra inputs"),
        ("/plan", {**plan_graph(3), "settings": {BIG: 1}}, "settings.x", "Extra inputs"),
        ("/plan", {**plan_graph(3), "settings": {"charge_policy": BIG}}, "settings.", "lazy"),
        ("/plan", {**plan_graph(3), "nodes": [{"kind": BIG}]}, "nodes.0.kind", "Input should"),
        # the app's own echo (app/seeds.py)
        ("/studies", {"seeds": BIG}, "seeds", "is not a seed"),
    ],
)
def test_a_500_kb_bad_value_is_echoed_in_a_few_hundred_characters(
    app_server, path, body, field, reason
) -> None:
    with app_server.client() as c:
        r = c.post(path, json=body)
    assert r.status_code == 422, r.text[:1000]
    assert len(r.content) < 4096, len(r.content)
    err = r.json()["errors"][0]
    assert err["field"].startswith(field), err
    assert reason in err["reason"], err
    assert r.json()["detail"].startswith(f"{err['field']}: ")
    for text in (err["field"], err["reason"]):
        if BIG[:1000] in text or "characters)" in text:  # an echo, cut, with its length
            assert "characters)" in text and BIG[:1000] not in text, text


def test_a_short_bad_value_is_echoed_whole(app_server) -> None:
    with app_server.client() as c:
        r = c.post("/runs", json={"preset": "nope"})
        assert r.json()["errors"][0]["field"] == "preset"
        assert r.json()["errors"][0]["reason"].startswith("unknown 'nope'; choose one of ")
        r = c.post("/runs", json={"config": {"world": {"colour": "red"}}})
        assert r.json()["errors"][0]["field"] == "config.world.colour"
        r = c.post("/studies", json={"seeds": "1-x"})
        assert r.json()["errors"][0]["reason"] == "'1-x' is not a seed or a range like 0-9"


def test_a_422_lists_its_first_errors_and_counts_the_rest(app_server) -> None:
    """10000 bad nodes in a 50 kB body: 20 errors and a count, not 10000 errors (a 400 kB
    body of 200000 was a 37 MB 422)."""
    raw = '{"nodes": [' + ",".join(["1"] * 10_000) + '], "edges": [], "time_limit": 1}'
    with app_server.client() as c:
        r = c.post("/plan", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and len(r.content) < 8192, len(r.content)
    errors = r.json()["errors"]
    assert [e["field"] for e in errors[:20]] == [f"nodes.{k}" for k in range(20)]
    assert errors[20:] == [{"field": None, "reason": "and 9980 more errors"}]
    assert r.json()["detail"].startswith("nodes.0: ")
    assert r.json()["detail"].endswith("; and 9980 more errors")


def test_an_infinite_time_limit_is_422(app_server) -> None:
    raw = json.dumps(plan_graph(3)).replace('"time_limit": 300.0', '"time_limit": Infinity')
    with app_server.client() as c:
        r = c.post("/plan", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["errors"][0]["field"] == "time_limit", r.text


def test_the_openapi_document_describes_every_error(app_server) -> None:
    with app_server.client() as c:
        spec = c.get("http://testserver/openapi.json").json()
    ops = {(p, m): op for p, item in spec["paths"].items() for m, op in item.items()}
    err = {"$ref": "#/components/schemas/ErrorBody"}
    for (path, method), op in ops.items():
        codes = op["responses"]
        assert codes["500"]["content"]["application/json"]["schema"] == err, (path, method)
        if "{" in path:
            assert "404" in codes, (path, method)
        if "requestBody" in op:
            assert {"400", "413", "422"} <= set(codes), (path, method)
        if "422" in codes:
            assert codes["422"]["content"]["application/json"]["schema"] == err
    assert {"429", "503"} <= set(ops[("/api/v1/plan", "post")]["responses"])
    assert "409" in ops[("/api/v1/runs/{run_id}/cancel", "post")]["responses"]
    schemas = spec["components"]["schemas"]
    assert "HTTPValidationError" not in schemas
    every = schemas["TraceOut"]["properties"]["every"]
    assert {"type": "null"} in every["anyOf"]
    assert schemas["PlanResponse"]["required"][-2:] == ["optimal", "bound"]
    created = schemas["RunOut"]["properties"]["created_at"]
    assert created["format"] == "date-time" and created["pattern"].startswith("(Z|")
    with app_server.client() as c:  # 404 and 405 in the same shape; OPTIONS lists every method
        r = c.get("/nothing-here")
        assert r.status_code == 404 and r.json()["errors"][0]["reason"]
        r = c.put("/runs")
        assert r.status_code == 405 and r.json()["errors"]
        assert r.headers["Allow"] == "GET, HEAD, OPTIONS, POST"
        r = c.options("/runs/1")
        assert r.status_code == 204 and r.headers["Allow"] == "DELETE, GET, HEAD, OPTIONS"
