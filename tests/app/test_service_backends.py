"""The service on each store (``server``: SQLite and PostgreSQL, tests/app/conftest.py): runs
are created and stored, and every timestamp the API serves is an aware UTC instant."""

from __future__ import annotations

import json
from datetime import UTC, datetime

from app.db.models import DB_INT_MAX
from tests.worlds import TINY_RUN

SMALL = {**TINY_RUN, "days": 1}


def _utc(stamp: str) -> datetime:
    """An API timestamp: ISO 8601 with the offset +00:00 written out."""
    assert stamp.endswith("+00:00"), stamp
    t = datetime.fromisoformat(stamp)
    assert t.utcoffset().total_seconds() == 0
    return t


def test_a_created_run_is_stored_and_its_timestamps_are_utc(server) -> None:
    """POST /runs answers 202 and the run is in the database (on PostgreSQL this was a 500:
    the world upsert's ON CONFLICT), with its timestamps aware in the JSON and the stream."""
    before = datetime.now(UTC)
    with server.client() as c:
        r = c.post("/runs", json=SMALL)
        assert r.status_code == 202, r.text
        run = r.json()
        assert _utc(run["created_at"]) >= before.replace(microsecond=0)
        got = c.get(f"/runs/{run['id']}").json()
        assert got["created_at"] == run["created_at"] and got["world_id"] == run["world_id"]
        (stored,) = server.query(
            "SELECT id, world_id, seed, generation, attempt FROM runs WHERE id = :id",
            id=run["id"],
        )
        assert stored == (run["id"], run["world_id"], 1, 0, 0)
        listed = c.get("/runs", params={"limit": 500}).json()["items"]
        assert all(_utc(x["created_at"]) for x in listed)
        for x in listed:
            for key in ("started_at", "finished_at"):
                assert x[key] is None or _utc(x[key])
        events = c.get(f"/runs/{run['id']}/events", params={"follow": "false"}, timeout=30)
        for line in events.text.splitlines():
            if line.startswith("data: "):
                _utc(json.loads(line[6:])["created_at"])
        c.post(f"/runs/{run['id']}/cancel")


def test_seeds_and_ids_use_all_64_bits(server) -> None:
    """The API takes seeds and ids up to 2^63 − 1: stored as such (BIGINT on PostgreSQL),
    an unknown id that large is a 404, not a database error."""
    with server.client() as c:
        r = c.post("/runs", json={**SMALL, "seed": DB_INT_MAX})
        assert r.status_code == 202, r.text
        run_id = r.json()["id"]
        assert c.get(f"/runs/{run_id}").json()["seed"] == DB_INT_MAX
        assert server.query("SELECT seed FROM runs WHERE id = :id", id=run_id) == [(DB_INT_MAX,)]
        assert c.get(f"/runs/{DB_INT_MAX}").status_code == 404
        assert c.get(f"/runs/{run_id}/days/{DB_INT_MAX}/plans").status_code in (200, 404)
        c.post(f"/runs/{run_id}/cancel")
