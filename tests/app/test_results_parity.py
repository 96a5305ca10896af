"""results.json, the store and the API serve one result model (``sim.results``).

The store's columns are declared for the migrations (``app/db/models.py``): each table holds
its record's fields by name, the rest of the record stored in other rows, and only the keys
and the service's own columns besides.

The same run, compared field by field:

A tiny run is made twice, by ``hierctl run`` (results.json) and by the service (the same
preset, seed and days; the engine is deterministic). Every field of results.json's days,
vehicles, plans, visits, traversals, traces and edges must be served with the same value,
and every field the API serves must be in results.json, but for the few listed below that
one side derives or that are wall times (present on both, their values differ per run).
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import pytest
from sqlalchemy import JSON
from typer.testing import CliRunner

from app.cli import cli
from app.db.models import Base, DayRow, EdgeBoundRow, PlanRow, PlanStopRow, VehicleDayRow
from app.db.store import columns
from app.schemas.days import StopOut
from planners.signals import Stop
from sim.results import (
    DayResult,
    EdgeDayBounds,
    MayBeNaN,
    PlanRecord,
    VehicleDay,
    fields_of,
    plain,
    totals_of,
)
from tests.app.conftest import finished, wait_for

RUN = {"preset": "small", "seed": 1, "days": 2}
TOL = 1e-9
WALL_TIMES = {"planning_s", "wall_s"}  # both sides have them; two runs differ
# the API's day aggregates of its vehicles (checked against results.json's vehicles)
DAY_AGGREGATES = {"customers_planned", "customers_served", "failures", "stranded", "replans"}
DAY_MIN_SOC = {"min_soc_planned", "min_soc_actual"}
# served elsewhere: the vehicle's plans, visits, divergences at /plans, traversals and trace
# at /trace; a plan's min_soc is its stops' lowest soc_ref
VEHICLE_ELSEWHERE = {"plans", "visits", "divergences", "traversals", "trace"}


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("parity")
    args = [f"--{k}={v}" for k, v in RUN.items()]
    r = CliRunner().invoke(cli, ["run", *args, "--out", str(out)])
    assert r.exit_code == 0, r.output
    return json.loads((out / "results.json").read_text())


def same(got: Any, want: Any, where: str) -> None:
    """Equal values, dicts with the same keys (floats to TOL), recursively."""
    if isinstance(want, dict):
        assert isinstance(got, dict), where
        only = f"only the API has {set(got) - set(want)}, results.json {set(want) - set(got)}"
        assert set(got) == set(want), f"{where}: {only}"
        for k in want:
            same(got[k], want[k], f"{where}.{k}")
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for k, (g, w) in enumerate(zip(got, want, strict=True)):
            same(g, w, f"{where}[{k}]")
    elif isinstance(want, float) and got is not None:
        assert got == pytest.approx(want, abs=TOL), where
    else:
        assert got == want, where


def test_a_plan_stop_has_one_shape_in_the_engine_the_store_and_the_api() -> None:
    """π1's Stop is what results.json writes by column, the store's row and the wire."""
    fields = {f.name for f in dataclasses.fields(Stop)}
    assert set(StopOut.model_fields) == fields
    assert {c.name for c in PlanStopRow.__table__.columns} - {"id", "plan_id", "seq"} == fields
    record = plain(PlanRecord(0.0, "day start", (Stop(0, 100.0, 0.0),), [], True))
    assert {"nodes" if f == "node" else f for f in fields} <= set(record)


# record, its table, the record's fields stored elsewhere, the table's columns of its own
TABLES: list[tuple[type, type[Base], set[str], set[str]]] = [
    # the vehicles: vehicle_days
    (DayResult, DayRow, {"vehicles"}, {"id", "run_id", "wall_s", "level0", "finished_at"}),
    # plans and stops: plans, plan_stops; traversals and trace: traces; replans: count of plans
    (
        VehicleDay,
        VehicleDayRow,
        {"plans", "traversals", "trace", "replans"},
        {"id", "run_id", "day"},
    ),
    # the stops by row (plan_stops); nodes ... min_soc: results.json's view of them by column
    (
        PlanRecord,
        PlanRow,
        {"nodes", "soc_ref", "k_ref", "charge_time", "min_soc"},
        {"id", "run_id", "day", "vehicle", "seq"},
    ),
    (EdgeDayBounds, EdgeBoundRow, set(), {"id", "run_id", "i", "j"}),
]


@pytest.mark.parametrize(
    ("record", "row", "elsewhere", "own"), TABLES, ids=lambda x: getattr(x, "__name__", "")
)
def test_each_table_holds_its_records_fields(record, row, elsewhere, own) -> None:
    """A field added to a record needs its column (and migration), or a place declared here."""
    declared = {**fields_of(record), **totals_of(record)}
    cols = {c.name: c for c in row.__table__.columns}
    assert set(declared) - columns(row) == elsewhere, f"{record.__name__} fields without a column"
    assert columns(row) - set(declared) == own, f"{row.__tablename__} columns of no field"
    for name in set(declared) & columns(row):
        tp, col = declared[name], cols[name]
        nan = getattr(tp, "__metadata__", ()) == (MayBeNaN,)
        assert col.nullable == nan, f"{row.__tablename__}.{name}: nullable as the record"
        base = float if nan else tp
        if base in (int, float, bool, str):
            assert issubclass(col.type.python_type, base), f"{row.__tablename__}.{name}"
        else:  # a list (of numbers, strings or records): JSON data
            assert isinstance(col.type, JSON), f"{row.__tablename__}.{name}: JSON"


def test_the_api_serves_every_field_of_results_json(server, results) -> None:
    with server.client() as c:
        r = c.post("/runs", json=RUN)
        assert r.status_code == 202, r.text
        run = wait_for(c, r.json()["id"], finished)
        assert run["status"] == "succeeded", run["error"]
        rid = run["id"]
        same(run["config"], results["config"], "config")
        days = c.get(f"/runs/{rid}/days").json()
        assert [d["day"] for d in days] == [d["day"] for d in results["days"]]
        for got, want in zip(days, results["days"], strict=True):
            _day(c, rid, got, want)
        _edges(c, rid, results["edges"])


def _day(c, rid: int, got: dict, want: dict) -> None:
    where = f"day {want['day']}"
    extra = DAY_AGGREGATES | DAY_MIN_SOC | {"wall_s"}
    assert set(got) - extra == set(want), where
    same({k: got[k] for k in want if k not in WALL_TIMES | {"vehicles"}},
         {k: want[k] for k in want if k not in WALL_TIMES | {"vehicles"}}, where)  # fmt: skip
    vs = want["vehicles"]
    assert got["customers_planned"] == sum(v["customers_planned"] for v in vs)
    assert got["customers_served"] == sum(v["customers_served"] for v in vs)
    assert got["failures"] == sum(v["failed"] for v in vs)
    assert got["stranded"] == sum(v["stranded"] for v in vs)
    assert got["replans"] == sum(v["replans"] for v in vs)
    for k in DAY_MIN_SOC:
        assert got[k] == pytest.approx(min(v[k] for v in vs), abs=TOL), k
    summaries = [{f: v[f] for f in v if f not in VEHICLE_ELSEWHERE} for v in vs]
    same(got["vehicles"], summaries, f"{where} vehicles")
    plans = c.get(f"/runs/{rid}/days/{want['day']}/plans").json()
    assert plans["day"] == want["day"]
    for pv, v in zip(plans["vehicles"], vs, strict=True):
        w = f"{where} vehicle {v['vehicle']}"
        assert set(pv) == {"vehicle", "plans", "visits", "divergences"}, w
        same(pv["vehicle"], v["vehicle"], w)
        same(pv["visits"], v["visits"], f"{w} visits")
        same(pv["divergences"], v["divergences"], f"{w} divergences")
        same([_columns(p) for p in pv["plans"]], v["plans"], f"{w} plans")
        assert [p["seq"] for p in pv["plans"]] == list(range(len(v["plans"])))
        _trace(c, rid, want["day"], v, w)


def _columns(plan: dict) -> dict:
    """A served plan by stop as results.json has it, by column (and its min_soc)."""
    out = {k: plan[k] for k in plan if k not in ("seq", "stops")}
    fields = set().union(*(s.keys() for s in plan["stops"]))
    out |= {"nodes" if f == "node" else f: [s[f] for s in plan["stops"]] for f in fields}
    out["min_soc"] = min(out["soc_ref"])
    return out


def _trace(c, rid: int, day: int, v: dict, where: str) -> None:
    tr = c.get(f"/runs/{rid}/days/{day}/vehicles/{v['vehicle']}/trace").json()
    same(tr["executed"], v["trace"], f"{where} trace")
    assert tr["n_steps"] == len(v["trace"]["t"])
    pi0 = []
    for t in v["traversals"]:
        plan_t = [x + t["depart_time"] for x in t["plan_t"]]
        pi0.append({"from_node": t["from_node"], "to_node": t["to_node"], "t": plan_t,
                    "soc": t["plan_soc"]})  # fmt: skip
    same(tr["planned"]["pi0"], pi0, f"{where} pi0")
    rest = [
        {k: x for k, x in t.items() if k not in ("plan_t", "plan_soc")} for t in v["traversals"]
    ]
    same(tr["traversals"], rest, f"{where} traversals")
    pi1 = [{k: p[k] for k in ("time", "cause")} for p in v["plans"]]
    assert [{k: p[k] for k in ("time", "cause")} for p in tr["planned"]["pi1"]] == pi1


def _edges(c, rid: int, want: dict) -> None:
    got = {f"{e['i']}-{e['j']}": e for e in c.get(f"/runs/{rid}/edges").json()}
    assert set(got) == set(want)
    for key, e in want.items():
        d = c.get(f"/runs/{rid}/edges/{e['i']}/{e['j']}").json()
        same(d["bounds"], e["bounds"], f"edge {key} bounds")
        obs = [[o["day"], o["vehicle"], o["time"], o["energy"]] for o in d["observations"]]
        same(sorted(obs), sorted(e["observations"]), f"edge {key} observations")
