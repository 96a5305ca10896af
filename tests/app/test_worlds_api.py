"""/api/v1/worlds in-process (TestClient: the app_server fixture; SQLite and PostgreSQL):
upload in every format, list, get, 422s naming the field and line, 404s, and runs on a stored
world."""

from __future__ import annotations

import json
from pathlib import Path

from tests.app.conftest import finished, wait_for

DATA = Path(__file__).resolve().parents[1] / "data" / "worlds"
TINY = (DATA / "tiny.toml").read_text()


def _upload(c, text: str, **extra) -> dict:
    r = c.post("/worlds", json={"text": text, **extra})
    assert r.status_code == 201, r.text
    assert r.headers["Location"] == f"/api/v1/worlds/{r.json()['id']}"
    return r.json()


def test_upload_list_and_get_a_world_in_every_format(app_server) -> None:
    with app_server.client() as c:
        tiny = _upload(c, TINY)
        assert (tiny["source"], tiny["name"], tiny["seed"]) == ("toml", "tiny", None)
        assert (tiny["n_customers"], tiny["n_chargers"], tiny["n_vehicles"]) == (4, 1, 2)
        assert tiny["labels"] == ["depot", "a", "b", "c", "d", "charger"]
        assert tiny["nodes"][1] == {"id": 1, "kind": "customer", "x": 30.0, "y": 40.0}
        assert tiny["warnings"] == []
        # the same world again (another format, another name) is the same stored world
        same = _upload(c, (DATA / "tiny.json").read_text(), format="json", name="again")
        assert same["id"] == tiny["id"]
        evrp = _upload(c, (DATA / "E-n22-k4.evrp").read_text())
        assert (evrp["source"], evrp["n_customers"], evrp["n_chargers"]) == ("evrp", 21, 8)
        assert any("DEMAND_SECTION dropped" in w for w in evrp["warnings"])
        schneider = _upload(c, (DATA / "c101C10.txt").read_text(), name="C101C10")
        assert (schneider["source"], schneider["name"]) == ("evrptw", "C101C10")
        assert any("ServiceTime dropped" in w for w in schneider["warnings"])

        page = c.get("/worlds", params={"uploaded": True}).json()
        ids = [w["id"] for w in page["items"]]
        assert ids[:3] == [schneider["id"], evrp["id"], tiny["id"]]
        assert all(w["seed"] is None for w in page["items"])
        assert "nodes" not in page["items"][0]  # the list is a summary
        got = c.get(f"/worlds/{evrp['id']}").json()
        assert got["config"]["layout"]["nodes"][0]["id"] == 1 and len(got["nodes"]) == 30
        r = c.get("/worlds/999999")
        assert r.status_code == 404 and r.json()["detail"] == "world 999999 not found"


def _line(text: str, needle: str) -> int:
    return next(n for n, line in enumerate(text.splitlines(), start=1) if needle in line)


def test_bad_uploads_are_422_naming_field_and_line(app_server) -> None:
    bad_x = TINY.replace("x = 90.0", 'x = "east"')
    bad_evrp = (DATA / "tiny.evrp").read_text().replace("6\n7\n", "6\n6\n")
    assert bad_evrp.splitlines()[26] == "6"  # line 27: the second 6
    cases = [
        ({"text": bad_x}, "text", f"line {_line(bad_x, 'east')}: nodes.2.x: Input should be"),
        ({"text": "speed = 3\n" + TINY}, "text", "line 1: speed: unknown key"),
        ({"text": bad_evrp}, "text", "line 27: STATIONS_COORD_SECTION: node 6 listed twice"),
        ({"text": TINY, "format": "xml"}, "format", "Input should be"),
        ({"text": TINY, "colour": "red"}, "colour", "Extra inputs"),
        ({"format": "toml"}, "text", "Field required"),
        ({"text": 3}, "text", "valid string"),
    ]
    with app_server.client() as c:
        for body, field, reason in cases:
            r = c.post("/worlds", json=body)
            assert r.status_code == 422, (body, r.text)
            (err,) = r.json()["errors"]
            assert err["field"] == field and reason in err["reason"], (body, err)
        big = json.loads((DATA / "tiny.json").read_text())
        big["nodes"] += [
            {"id": f"x{k}", "kind": "customer", "x": float(k), "y": 1.0} for k in range(57)
        ]
        r = c.post("/worlds", json={"text": json.dumps(big)})
        assert r.status_code == 422
        assert r.json()["detail"] == "text: 61 customers; at most 60 on this server"


def test_a_run_on_a_stored_world(app_server) -> None:
    with app_server.client() as c:
        world = _upload(c, TINY)
        r = c.post("/runs", json={"world_id": world["id"], "days": 1, "seed": 4})
        assert r.status_code == 202, r.text
        run = wait_for(c, r.json()["id"], finished)
        assert run["status"] == "succeeded", run
        assert (run["world_id"], run["preset"], run["seed"]) == (
            world["id"],
            f"world:{world['id']}",
            4,
        )
        assert run["config"]["world"]["layout"]["nodes"][0]["id"] == "depot"
        truth = c.get(f"/runs/{run['id']}/world").json()
        assert truth["seed"] == 4 and [n["x"] for n in truth["nodes"]] == [
            n["x"] for n in world["nodes"]
        ]
        # the fixed edge depot-a is the file's, the others drawn with the run's seed
        edge = next(e for e in truth["edges"] if (e["i"], e["j"]) == (0, 1))
        assert (edge["alpha_min"], edge["alpha_max"], edge["v_max"]) == (0.25, 0.3, 4.0)
        more = c.post("/runs", json={"continue_from": run["id"], "days": 1})
        assert more.status_code == 202, more.text
        assert more.json()["world_id"] == world["id"]
        wait_for(c, more.json()["id"], finished)

        refused = [
            ({"world_id": world["id"], "preset": "small"}, "preset", "not both"),
            ({"world_id": 999999}, "world_id", "no world 999999"),
            (
                {"world_id": world["id"], "config": {"world": {"time_limit": 10.0}}},
                "config.world",
                "upload a changed world",
            ),
            ({"world_id": world["id"], "continue_from": run["id"]}, "world_id", "leave"),
            ({"world_id": 0}, "world_id", "greater than or equal to 1"),
        ]
        for body, field, reason in refused:
            r = c.post("/runs", json=body)
            assert r.status_code == 422, (body, r.text)
            (err,) = r.json()["errors"]
            assert err["field"] == field and reason in err["reason"], (body, err)


def test_generated_worlds_are_listed_with_their_seed(app_server) -> None:
    with app_server.client() as c:
        r = c.post("/runs", json={"preset": "small", "days": 1, "seed": 11})
        assert r.status_code == 202, r.text
        wid = r.json()["world_id"]
        generated = c.get("/worlds", params={"uploaded": False}).json()["items"]
        mine = next(w for w in generated if w["id"] == wid)
        assert (mine["source"], mine["seed"], mine["n_customers"]) == ("generated", 11, 6)
        again = c.post("/runs", json={"world_id": wid, "days": 1})
        assert again.status_code == 202 and again.json()["seed"] == 11
        assert again.json()["world_id"] == wid
        r = c.post("/runs", json={"world_id": wid, "seed": 12})
        assert r.status_code == 422 and r.json()["errors"][0]["field"] == "seed"
        for run_id in (r_id for r_id in (again.json()["id"],)):
            wait_for(c, run_id, finished)
