"""Alembic owns the schema: the migrations build exactly the models' tables, on SQLite and
on PostgreSQL (``db_url``: tests/db_backends.py); the SQLite-only checks say so."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, select, text
from typer.testing import CliRunner

from app.cli import cli
from app.db.migrate import current, upgrade
from app.db.models import DB_INT_MAX, Base
from app.db.session import make_engine, make_session_factory

HEAD = "0009"


def test_models_and_migrations_agree(db_url) -> None:
    upgrade(db_url)
    engine = make_engine(db_url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == [], f"models and migrations differ: {diff}"


def test_upgrade_is_idempotent_and_reports_the_head(db_url) -> None:
    assert current(db_url) is None
    upgrade(db_url)
    upgrade(db_url)
    assert current(db_url) == HEAD
    engine = make_engine(db_url)
    tables = set(inspect(engine).get_table_names())
    engine.dispose()
    assert {"runs", "days", "plans", "plan_stops", "traces", "edge_observations"} <= tables
    assert {"edge_bounds", "events", "worlds", "vehicle_days", "studies", "study_runs"} <= tables


def _insert_0001_history(url: str) -> None:
    """A world, a finished run with a day, bounds and an event, as 0001 stored them: naive
    UTC timestamps (PostgreSQL's TIMESTAMP WITHOUT TIME ZONE)."""
    stamp = "'2026-01-01 12:00:00'"
    engine = make_engine(url)
    with engine.begin() as db:
        db.execute(
            text(
                "INSERT INTO worlds (key, seed, config, n_nodes, positions, kinds, created_at) "
                f"VALUES ('k', 0, '{{}}', 3, '[]', '[]', {stamp})"
            )
        )
        db.execute(
            text(
                "INSERT INTO runs (world_id, status, preset, seed, p_e, replan, config, "
                "first_day, last_day, days_done, cancel_requested, created_at, started_at, "
                "updated_at) VALUES (1, 'succeeded', 'paper', 0, 0.5, 'never', '{}', 1, 2, 2, "
                f"false, {stamp}, {stamp}, {stamp})"
            )
        )
        db.execute(
            text(
                "INSERT INTO days (run_id, day, customers_planned, customers_served, failures, "
                "stranded, replans, unserved, unservable, planning_s, wall_s, finished_at) "
                f"VALUES (1, 1, 3, 3, 0, 0, 0, '[]', '[]', 0.1, 1.0, {stamp})"
            )
        )
        db.execute(
            text(
                "INSERT INTO events (run_id, kind, day, data, created_at) "
                f"VALUES (1, 'day_finished', 1, '{{}}', {stamp})"
            )
        )
        for d in (0, 1, 2):
            for j in (1, 2):
                db.execute(
                    text(
                        "INSERT INTO edge_bounds (run_id, day, i, j, count, time_lo, time_hi, "
                        "energy_lo, energy_hi) VALUES (1, :d, 0, :j, :d, 1.0, 2.0, 3.0, 4.0)"
                    ),
                    {"d": d, "j": j},
                )
    engine.dispose()


def test_upgrading_0001_to_head_keeps_rows_and_their_instants(db_url) -> None:
    """Every row stays; a naive UTC timestamp comes back as that instant, aware; the new
    columns of runs have their defaults; seeds and ids take 64-bit values afterwards."""
    from app.db.models import DayRow, EdgeBoundRow, EventRow, RunRow, WorldRow

    upgrade(db_url, "0001")
    _insert_0001_history(db_url)
    upgrade(db_url)
    assert current(db_url) == HEAD
    noon = datetime(2026, 1, 1, 12, tzinfo=UTC)
    engine = make_engine(db_url)
    factory = make_session_factory(engine)
    with factory() as s:
        run = s.get(RunRow, 1)
        assert (run.status, run.days_done, run.generation, run.attempt) == ("succeeded", 2, 0, 0)
        assert run.lease_expires_at is None and run.worker is None
        stamps = [
            run.created_at,
            run.started_at,
            run.updated_at,
            s.get(WorldRow, 1).created_at,
            s.scalar(select(DayRow.finished_at)),
            s.scalar(select(EventRow.created_at)),
        ]
        assert stamps == [noon] * 6 and all(t.tzinfo is UTC for t in stamps)
        bounds = s.execute(
            select(EdgeBoundRow.day, EdgeBoundRow.i, EdgeBoundRow.j, EdgeBoundRow.count).order_by(
                EdgeBoundRow.day, EdgeBoundRow.j
            )
        ).all()
        assert [tuple(b) for b in bounds] == [(d, 0, j, d) for d in (0, 1, 2) for j in (1, 2)]
    with factory.begin() as s:  # 64-bit seeds and ids fit (PostgreSQL: BIGINT since 0004)
        big = WorldRow(id=DB_INT_MAX - 1, key="big", seed=DB_INT_MAX, config={}, n_nodes=1)
        s.add(big)
        big.positions, big.kinds = [], []
    with factory() as s:
        assert s.get(WorldRow, DB_INT_MAX - 1).seed == DB_INT_MAX
        assert s.get(RunRow, DB_INT_MAX) is None
    engine.dispose()


def test_downgrading_0004_and_upgrading_again_keeps_the_instants(db_url) -> None:
    from alembic import command

    from app.db.migrate import alembic_config
    from app.db.models import RunRow

    upgrade(db_url, "0001")
    _insert_0001_history(db_url)
    upgrade(db_url)
    command.downgrade(alembic_config(db_url), "0003")
    engine = make_engine(db_url)
    cols = {c["name"] for c in inspect(engine).get_columns("runs")}
    assert "lease_expires_at" not in cols and "generation" not in cols
    with engine.connect() as conn:  # naive UTC again, as 0001 wrote it
        (created,) = conn.execute(text("SELECT created_at FROM runs")).one()
    assert str(created).startswith("2026-01-01 12:00:00")
    engine.dispose()
    upgrade(db_url)
    engine = make_engine(db_url)
    with make_session_factory(engine)() as s:
        assert s.get(RunRow, 1).created_at == datetime(2026, 1, 1, 12, tzinfo=UTC)
    engine.dispose()


def test_upgrading_a_stored_history_keeps_every_row(tmp_path) -> None:
    """0001 → head on a database with a run's bounds: the rows stay, the new index serves
    (SQLite: its query plan and 0003's AUTOINCREMENT)."""
    import sqlite3

    path = tmp_path / "h.db"
    url = f"sqlite:///{path}"
    upgrade(url, "0001")
    stamp = "'2026-01-01 00:00:00'"
    with sqlite3.connect(path) as db:
        db.execute(
            "INSERT INTO worlds (id, key, seed, config, n_nodes, positions, kinds, created_at) "
            f"VALUES (1, 'k', 0, '{{}}', 3, '[]', '[]', {stamp})"
        )
        db.execute(
            "INSERT INTO runs (id, world_id, status, preset, seed, p_e, replan, config, "
            "first_day, last_day, days_done, cancel_requested, created_at, updated_at) "
            f"VALUES (1, 1, 'succeeded', 'paper', 0, 0.5, 'never', '{{}}', 1, 2, 2, 0, {stamp}, "
            f"{stamp})"
        )
        db.executemany(
            "INSERT INTO edge_bounds (run_id, day, i, j, count, time_lo, time_hi, energy_lo, "
            "energy_hi) VALUES (1, ?, 0, ?, ?, 1.0, 2.0, 3.0, 4.0)",
            [(d, j, d) for d in (0, 1, 2) for j in (1, 2)],
        )
    upgrade(url)
    assert current(url) == HEAD
    with sqlite3.connect(path) as db:
        rows = db.execute("SELECT day, i, j, count FROM edge_bounds ORDER BY day, j").fetchall()
        plan = " ".join(
            str(r[-1])
            for r in db.execute(
                "EXPLAIN QUERY PLAN SELECT max(day) FROM edge_bounds WHERE run_id = 1 GROUP BY i, j"
            )
        )
    assert rows == [(d, 0, j, d) for d in (0, 1, 2) for j in (1, 2)]
    assert "ix_edge_bounds_run_edge_day" in plan
    with sqlite3.connect(path) as db:
        (sql,) = db.execute("SELECT sql FROM sqlite_master WHERE name = 'runs'").fetchone()
        run = db.execute("SELECT id, status, days_done FROM runs").fetchall()
    assert "AUTOINCREMENT" in sql  # 0003 copied the table; the run and its bounds stayed
    assert run == [(1, "succeeded", 2)]


def test_a_deleted_runs_id_is_never_given_to_another(db_url) -> None:
    """SQLite since 0003's AUTOINCREMENT; PostgreSQL's sequences never reuse ids."""
    from app.db.models import RunRow
    from app.runs import create_run, delete_run
    from app.schemas.runs import RunCreate
    from app.settings import Settings

    url = db_url
    upgrade(url)
    engine = make_engine(url)
    factory = make_session_factory(engine)
    new = RunCreate(preset="small", days=1)
    with factory.begin() as s:
        ids = [create_run(s, new, Settings()).id for _ in range(2)]
    with factory.begin() as s:
        run = s.get(RunRow, ids[1])
        run.status = "succeeded"
        s.flush()
        delete_run(s, run.id)  # the newest run: its id used to come back
    with factory.begin() as s:
        again = create_run(s, new, Settings()).id
    engine.dispose()
    assert ids == [1, 2] and again == 3


def test_downgrade_removes_the_schema(db_url) -> None:
    from alembic import command

    from app.db.migrate import alembic_config

    url = db_url
    upgrade(url)
    command.downgrade(alembic_config(url), "base")
    engine = make_engine(url)
    assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
    engine.dispose()
    assert current(url) is None


def test_sqlite_connections_use_wal_and_a_busy_timeout(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'h.db'}", busy_timeout_ms=1234)
    with engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA busy_timeout")).scalar() == 1234
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
    engine.dispose()


def test_db_upgrade_command(db_url) -> None:
    url = db_url
    res = CliRunner().invoke(cli, ["db", "upgrade", "--database-url", url])
    assert res.exit_code == 0, res.output
    assert HEAD in res.output
    res = CliRunner().invoke(cli, ["db", "current", "--database-url", url])
    assert res.output.strip() == HEAD


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["current", "--database-url", "bogus://"], "not a usable SQLAlchemy URL"),
        (["upgrade", "nosuchrev"], "Can't locate revision"),
        (["current", "--database-url", "sqlite:////nonexistent/dir/x.db"], "cannot open"),
    ],
)
def test_db_command_errors_are_messages(tmp_path, args, says) -> None:
    if "--database-url" not in args:
        args = [*args, "--database-url", f"sqlite:///{tmp_path / 'h.db'}"]
    res = CliRunner().invoke(cli, ["db", *args])
    assert res.exit_code == 2, res.output
    assert says in " ".join(res.output.split()) and "Traceback" not in res.output


def test_default_database_is_a_file_in_the_data_dir(tmp_path, monkeypatch) -> None:
    from app.settings import Settings

    monkeypatch.delenv("HIERCTL_DATABASE_URL", raising=False)
    monkeypatch.setenv("HIERCTL_DATA_DIR", str(tmp_path / "d"))
    url = Settings().url()
    assert url == f"sqlite:///{(tmp_path / 'd' / 'hierctl.db').resolve()}"
    monkeypatch.setenv("HIERCTL_DATABASE_URL", "sqlite:///elsewhere.db")
    assert Settings().url() == "sqlite:///elsewhere.db"


def test_0006_keeps_generated_worlds_and_stores_uploaded_ones(db_url) -> None:
    """0005 → 0006: the stored world is ``generated``; an uploaded one has no seed; back to
    0005 the uploaded worlds go (their NULL seed has no place there), the generated stay."""
    from alembic import command

    from app.db.migrate import alembic_config

    upgrade(db_url, "0005")
    _insert_0001_history(db_url)
    upgrade(db_url)
    engine = make_engine(db_url)
    with engine.begin() as db:
        assert db.execute(text("SELECT source, seed FROM worlds")).all() == [("generated", 0)]
        db.execute(
            text(
                "INSERT INTO worlds (key, seed, config, n_nodes, positions, kinds, created_at, "
                "source, name, text, warnings) VALUES ('u', NULL, '{}', 2, '[]', '[]', "
                "'2026-01-02 00:00:00', 'evrp', 'E-n22-k4', 'NAME: x', '[]')"
            )
        )
    engine.dispose()
    command.downgrade(alembic_config(db_url), "0005")
    engine = make_engine(db_url)
    assert "source" not in {c["name"] for c in inspect(engine).get_columns("worlds")}
    with engine.connect() as conn:
        assert conn.execute(text("SELECT key FROM worlds")).scalars().all() == ["k"]
    engine.dispose()
