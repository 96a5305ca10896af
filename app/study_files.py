"""A study's per-run rows from where they are kept: the database, study.json(.gz), study.csv.

``hierctl study compare`` reads two studies through :func:`load_study`; each is its spec
(what it computed: preset, days, config, grid; what a CSV does not record is unknown) and
its rows as ``app.studies.study_table`` makes them. A missing, unreadable or malformed
source is a :class:`StudySourceError` naming it, never a traceback.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# study.csv's columns: one row a cell, the lists space-separated, Level 0's totals flattened
CSV_COLUMNS = (
    "population", "seed", "p_e", "replan", "run_id", "status", "n_vehicles",
    "served_per_day", "planned_per_day", "failures_per_day", "strands_per_day",
    "failed_vehicle_days", "first_failure_day", "unreachable_day1",
    "level0_arrivals_below_beyond_tol", "level0_time_rises_same_model",
    "level0_lmpc_fallbacks", "wall_s",
)  # fmt: skip
_LISTS = ("served_per_day", "planned_per_day", "failures_per_day", "strands_per_day")
_LEVEL0 = ("arrivals_below_beyond_tol", "time_rises_same_model", "lmpc_fallbacks")
# what must agree between two compared studies (``--allow-different`` names exceptions)
COMPARED_FIELDS = ("preset", "days", "config", "conditioned", "grid")


class StudySourceError(ValueError):
    """A study that cannot be read: the message names the source and why."""


@dataclass
class StudySource:
    name: str  # as the user gave it
    spec: dict[str, Any]  # {} where the source does not record it (a CSV)
    rows: list[dict[str, Any]]
    meta: dict[str, Any] = field(default_factory=dict)  # commit, machine of a reference

    def days(self) -> int | None:
        if self.spec.get("days") is not None:
            return int(self.spec["days"])
        lengths = [len(r["served_per_day"]) for r in self.rows if r.get("status") == "succeeded"]
        return max(lengths) if lengths else None

    def grid(self) -> dict[str, list[Any]]:
        return {
            "seeds": sorted({int(r["seed"]) for r in self.rows}),
            "p_e": sorted({float(r["p_e"]) for r in self.rows}),
            "replan": sorted({str(r["replan"]) for r in self.rows}),
        }


def csv_row(r: dict[str, Any]) -> dict[str, Any]:
    """A study-table row as study.csv writes it."""
    out = {k: r.get(k) for k in CSV_COLUMNS}
    for k in _LISTS:
        out[k] = " ".join(map(str, r.get(k) or []))
    q = r.get("level0")
    for k in _LEVEL0:
        out[f"level0_{k}"] = "" if q is None else q[k]
    return out


def _from_csv(text: str, name: str) -> list[dict[str, Any]]:
    rows = []
    reader = csv.DictReader(io.StringIO(text))
    need = {"population", "seed", "p_e", "replan", "status", *_LISTS, "n_vehicles"}
    missing = need - set(reader.fieldnames or [])
    if missing:
        raise StudySourceError(f"{name}: not a study.csv (no column {sorted(missing)[0]!r})")
    for line, r in enumerate(reader, start=2):
        try:
            row: dict[str, Any] = {
                "population": r["population"],
                "seed": int(r["seed"]),
                "p_e": float(r["p_e"]),
                "replan": r["replan"],
                "status": r["status"],
                "n_vehicles": int(r["n_vehicles"]) if r["n_vehicles"] else None,
            }
            for k in _LISTS:
                row[k] = [int(x) for x in r[k].split()]
            level0 = [r.get(f"level0_{k}") or "" for k in _LEVEL0]
            pairs = zip(_LEVEL0, level0, strict=True)
            row["level0"] = None if "" in level0 else {k: float(v) for k, v in pairs}
        except (TypeError, ValueError) as e:
            raise StudySourceError(f"{name}, line {line}: {e}") from None
        rows.append(row)
    return rows


def _from_json(data: Any, name: str) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise StudySourceError(f"{name}: not a study.json (no list 'runs')")
    rows = data["runs"]
    for i, r in enumerate(rows):
        if not isinstance(r, dict) or not {"seed", "p_e", "replan", "status"} <= r.keys():
            raise StudySourceError(f"{name}: runs[{i}] is not a study row")
        r.setdefault("population", "all")
    spec = data["spec"] if isinstance(data.get("spec"), dict) else {}
    meta = {k: data[k] for k in ("commit", "machine", "recorded_at", "study") if k in data}
    return spec, rows, meta


def load_file(path: Path) -> StudySource:
    """study.json, study.json.gz or study.csv (a reference study is a study.json.gz)."""
    name = str(path)
    try:
        raw = path.read_bytes()
        text = gzip.decompress(raw).decode() if raw[:2] == b"\x1f\x8b" else raw.decode()
    except FileNotFoundError:
        raise StudySourceError(f"{name}: no such file") from None
    except (OSError, EOFError, UnicodeDecodeError, gzip.BadGzipFile) as e:
        raise StudySourceError(f"{name}: cannot read it ({e})") from None
    if path.suffix == ".csv" or path.name.endswith(".csv.gz"):
        return StudySource(name, {}, _from_csv(text, name))
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        where = f"line {e.lineno}, column {e.colno}"
        raise StudySourceError(f"{name}: not valid JSON ({where})") from None
    spec, rows, meta = _from_json(data, name)
    return StudySource(name, spec, rows, meta)


def load_stored(study_id: int, url: str) -> StudySource:
    """A study of the database at ``url``, as its table."""
    from app.db.session import make_engine, make_session_factory
    from app.errors import NotFound
    from app.studies import get_study, study_table

    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as s:
            try:
                row = get_study(s, study_id)
            except NotFound:
                raise StudySourceError(f"study {study_id}: not in the database") from None
            return StudySource(f"study {study_id}", dict(row.spec), study_table(s, study_id))
    finally:
        engine.dispose()


def differing_fields(
    a: StudySource, b: StudySource, ignore: AbstractSet[str] = frozenset()
) -> list[str]:
    """Which of :data:`COMPARED_FIELDS` differ between the two studies, each as
    'field: A … against B …'; a field neither records is not compared. ``ignore``: grid
    fields (p_e, seeds, replan) fixed by a filter on both sides."""
    out = []
    for f in COMPARED_FIELDS:
        va: Any
        vb: Any
        if f == "days":
            va, vb = a.days(), b.days()
        elif f == "grid":
            ga, gb = a.grid(), b.grid()
            va = {k: v for k, v in ga.items() if k not in ignore}
            vb = {k: v for k, v in gb.items() if k not in ignore}
        elif f in a.spec or f in b.spec:
            if not a.spec or not b.spec:  # one is a CSV: unknown there, not compared
                continue
            va, vb = a.spec.get(f), b.spec.get(f)
        else:
            continue
        if va != vb:
            out.append(f"{f}: {_short(va)} in A against {_short(vb)} in B")
    return out


def _short(v: Any) -> str:
    s = json.dumps(v, sort_keys=True)
    return s if len(s) <= 80 else s[:77] + "…"
