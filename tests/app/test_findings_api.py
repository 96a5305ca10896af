"""/findings in-process (TestClient: the app_server fixture): the paper's checks on stored
runs of one world."""

from __future__ import annotations

import pytest

from sim.findings import CHECKS, RunOutline, paper_findings
from tests.app.conftest import finished, wait_for
from tests.worlds import TINY_RUN


@pytest.fixture(scope="module")
def trio(app_server) -> dict[str, int]:
    """P_E 0.95 and 0.5 planned once a day and P_E 0.5 on_divergence, one world, 3 days."""
    roles = {
        "pe095": (0.95, "never"),
        "pe05": (0.5, "never"),
        "on_divergence": (0.5, "on_divergence"),
    }
    ids = {}
    with app_server.client() as c:
        for role, (p_e, replan) in roles.items():
            body = {**TINY_RUN, "days": 3, "p_e": p_e, "replan": replan}
            r = c.post("/runs", json=body)
            assert r.status_code == 202, r.text
            ids[role] = r.json()["id"]
        for rid in ids.values():
            assert wait_for(c, rid, finished)["status"] == "succeeded"
    return ids


def _outline_from_days(client, run_id: int) -> RunOutline:
    days = client.get(f"/runs/{run_id}/days").json()
    day1 = [v["customers_planned"] for v in days[0]["vehicles"]]
    return RunOutline(
        [d["customers_planned"] for d in days],
        day1,
        [d["stranded"] for d in days],
        [d["failures"] for d in days],
    )


def test_findings_of_three_runs_match_their_days(app_server, trio) -> None:
    with app_server.client() as c:
        r = c.get("/findings", params=trio)
        assert r.status_code == 200, r.text
        got = r.json()
        outlines = {k: _outline_from_days(c, trio[k]) for k in trio}
        want = paper_findings(*outlines.values())
        want_days = {k: o.failures for k, o in outlines.items()}
        two = c.get("/findings", params={"pe095": trio["pe095"], "pe05": trio["pe05"]}).json()
    assert got["runs"] == trio and got["days"] == 3 and set(got["checks"]) == set(CHECKS)
    assert got["passed"] == want.passed and got["measured"] == want.measured
    assert got["passed"]["rise"] is None  # three days cannot show a rise
    # two runs given decide ondiv, unless neither failed on their days (0 vs 0: undecided)
    neither = not any(want_days["pe05"]) and not any(want_days["on_divergence"])
    assert (got["passed"]["ondiv"] is None) == neither
    assert two["passed"]["ondiv"] is None and two["measured"]["ondiv"] == "no on_divergence run"


def test_findings_name_the_run_at_fault(app_server, trio) -> None:
    with app_server.client() as c:
        body = {**TINY_RUN, "seed": 2, "days": 1, "p_e": 0.5, "replan": "never"}
        other = c.post("/runs", json=body)
        wait_for(c, other.json()["id"], finished)
        cases = [
            ({"pe095": trio["pe05"], "pe05": trio["pe05"]}, "pe095", "needs P_E 0.95"),
            ({"pe095": trio["pe095"], "pe05": trio["on_divergence"]}, "pe05", "replan never"),
            ({"pe095": trio["pe095"], "pe05": other.json()["id"]}, "pe05", "one world"),
            ({"pe095": trio["pe095"]}, "pe05", ""),
            ({"pe095": "x", "pe05": trio["pe05"]}, "pe095", ""),
        ]
        for params, field, needle in cases:
            r = c.get("/findings", params=params)
            assert r.status_code == 422, (params, r.text)
            err = r.json()
            assert err["errors"][0]["field"] == field, err
            assert needle in err["detail"], err
        r = c.get("/findings", params={"pe095": 424242, "pe05": trio["pe05"]})
        assert r.status_code == 404 and "424242" in r.json()["detail"]
