"""/api/v1/studies in-process (TestClient: the app_server fixture; SQLite and PostgreSQL):
launch, progress, statistics, the same spec again, 422s naming the field, cancel, resume and
delete."""

from __future__ import annotations

import time

import httpx

STUDY = {"preset": "small", "seeds": "0-1", "p_e": [0.5, 0.95], "replan": ["never"], "days": 2}


def _wait(c: httpx.Client, sid: int, pred, timeout: float = 180.0) -> dict:
    t0 = time.monotonic()
    while True:
        study = c.get(f"/studies/{sid}").json()
        if pred(study):
            return study
        assert time.monotonic() - t0 < timeout, study
        time.sleep(0.2)


def test_a_study_runs_and_serves_its_statistics(app_server) -> None:
    with app_server.client() as c:
        r = c.post("/studies", json=STUDY)
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        assert r.headers["Location"] == f"/api/v1/studies/{sid}"
        assert r.json()["progress"]["runs_total"] == 4
        again = c.post("/studies", json={**STUDY, "seeds": [1, 0], "max_fail_rate": 0.2})
        assert again.status_code == 200 and again.json()["id"] == sid
        study = _wait(c, sid, lambda s: s["status"] != "running")
        assert study["status"] == "succeeded", study
        assert study["progress"]["days_done"] == 8 and study["progress"]["runs_succeeded"] == 4
        stats = study["stats"]
        assert stats["complete"] and stats["cells_analysed"] == 4
        rows = c.get(f"/studies/{sid}/runs").json()
        assert len(rows) == 4 and all(len(row["served_per_day"]) == 2 for row in rows)
        for row in rows:  # the study's runs are ordinary runs
            run = c.get(f"/runs/{row['run_id']}").json()
            want = (row["seed"], row["p_e"], "succeeded")
            assert (run["seed"], run["p_e"], run["status"]) == want
            days = c.get(f"/runs/{row['run_id']}/days").json()
            assert [d["customers_served"] for d in days] == row["served_per_day"]
        listed = c.get("/studies").json()
        assert listed["total"] >= 1 and listed["items"][0]["stats"] is None
        assert c.get(f"/studies/{sid}", params={"max_fail_rate": 0.5}).status_code == 200
        assert c.delete(f"/studies/{sid}").status_code == 204
        assert c.get(f"/studies/{sid}").status_code == 404
        assert c.get(f"/runs/{rows[0]['run_id']}").status_code == 404


def test_bad_studies_are_422_naming_the_field(app_server) -> None:
    with app_server.client() as c:
        cases = [
            ({**STUDY, "p_e": [0.5, 1.5]}, "p_e"),
            ({**STUDY, "seeds": "0-x"}, "seeds"),
            ({**STUDY, "seeds": "0-100000"}, "seeds"),  # over the server's cap of runs
            ({**STUDY, "replan": ["sometimes"]}, "replan"),
            ({**STUDY, "preset": "nope"}, "preset"),
            ({**STUDY, "config": {"world": {"n_customers": 0}}}, "config.world.n_customers"),
            ({**STUDY, "max_fail_rate": 2}, "max_fail_rate"),
        ]
        before = c.get("/runs").json()["total"]
        for body, field in cases:
            r = c.post("/studies", json=body)
            assert r.status_code == 422, (body, r.text)
            assert field in r.text, (field, r.text)
        assert c.get("/runs").json()["total"] == before  # nothing stored
        assert c.get("/studies/999999").status_code == 404


def test_cancel_then_resume_then_delete(app_server) -> None:
    with app_server.client() as c:
        sid = c.post("/studies", json={**STUDY, "seeds": "5-6", "days": 200}).json()["id"]
        _wait(c, sid, lambda s: s["progress"]["days_done"] >= 1)
        assert c.delete(f"/studies/{sid}").status_code == 409  # runs active
        assert c.post(f"/studies/{sid}/cancel").status_code == 202
        study = _wait(c, sid, lambda s: s["status"] != "running")
        assert study["status"] == "cancelled", study
        done = study["progress"]["days_done"]
        assert 0 < done < 800
        r = c.post(f"/studies/{sid}/resume")
        assert r.status_code == 202 and r.json()["status"] == "running"
        _wait(c, sid, lambda s: s["progress"]["days_done"] > done)
        c.post(f"/studies/{sid}/cancel")
        _wait(c, sid, lambda s: s["status"] != "running")
        assert c.delete(f"/studies/{sid}").status_code == 204
