"""GET /metrics (app/metrics.py) in-process: Prometheus's text format, the runs by status,
state changes and day durations read from the database since start, HTTP latency by route."""

from __future__ import annotations

import time

from prometheus_client.parser import text_string_to_metric_families

from tests.app.conftest import InProcess, finished, wait_for
from tests.worlds import TINY_RUN

SERVER_BACKENDS = ["sqlite"]


def _samples(text: str) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


def test_metrics_follow_a_run(app_server: InProcess) -> None:
    with app_server.client() as c:
        base = _samples(c.get("http://testserver/metrics").text)
        run = c.post("/runs", json={**TINY_RUN, "days": 2}).json()
        wait_for(c, run["id"], finished)
        c.get(f"/runs/{run['id']}")
        r = c.get("http://testserver/metrics")
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/plain")
        now = _samples(r.text)

    def delta(name: str, **labels: str) -> float:
        key = (name, tuple(sorted(labels.items())))
        return now.get(key, 0.0) - base.get(key, 0.0)

    assert now[("hierctl_database_up", ())] == 1
    assert delta("hierctl_runs", status="succeeded") == 1
    assert now[("hierctl_runs", (("status", "queued"),))] == 0
    assert delta("hierctl_day_duration_seconds_count") == 2  # its two days
    assert delta("hierctl_run_transitions_total", action="create") == 1
    assert delta("hierctl_run_transitions_total", action="claim") == 1
    assert delta("hierctl_run_transitions_total", action="succeed") == 1
    # the route's template, not the path: bounded labels
    key = "hierctl_http_request_duration_seconds_count"
    assert delta(key, method="GET", route="/api/v1/runs/{run_id}", status="200") >= 1
    assert delta(key, method="POST", route="/api/v1/runs", status="202") == 1
    assert all("/runs/" + str(run["id"]) not in str(k) for k in now)
    assert ("hierctl_write_line_rejected_total", ()) in now


def test_an_unknown_path_is_one_label(app_server: InProcess) -> None:
    with app_server.client() as c:
        for i in range(3):
            assert c.get(f"http://testserver/nothing/{i}").status_code == 404
        time.sleep(0.01)
        now = _samples(c.get("http://testserver/metrics").text)
    key = (
        "hierctl_http_request_duration_seconds_count",
        (("method", "GET"), ("route", "<unmatched>"), ("status", "404")),
    )
    assert now[key] >= 3


def test_a_plan_is_counted_by_its_outcome(app_server: InProcess) -> None:
    from tests.app.plan_bodies import plan_graph

    with app_server.client() as c:
        base = _samples(c.get("http://testserver/metrics").text)
        r = c.post("/plan", json=plan_graph(4, 1))
        assert r.status_code == 200, r.text
        now = _samples(c.get("http://testserver/metrics").text)
    outcome = r.json()["bound"] or "optimal"
    key = ("hierctl_plan_duration_seconds_count", (("outcome", outcome),))
    assert now[key] - base.get(key, 0.0) == 1
