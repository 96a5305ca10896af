"""Alembic owns the schema: the migrations build exactly the models' tables."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text
from typer.testing import CliRunner

from app.cli import cli
from app.db.migrate import current, upgrade
from app.db.models import Base
from app.db.session import make_engine

HEAD = "0003"


def test_models_and_migrations_agree(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'h.db'}"
    upgrade(url)
    engine = make_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == [], f"models and migrations differ: {diff}"


def test_upgrade_is_idempotent_and_reports_the_head(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'h.db'}"
    assert current(url) is None
    upgrade(url)
    upgrade(url)
    assert current(url) == HEAD
    tables = set(inspect(make_engine(url)).get_table_names())
    assert {"runs", "days", "plans", "plan_stops", "traces", "edge_observations"} <= tables
    assert {"edge_bounds", "events", "worlds", "vehicle_days"} <= tables


def test_upgrading_a_stored_history_keeps_every_row(tmp_path) -> None:
    """0001 → head on a database with a run's bounds: the rows stay, the new index serves."""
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


def test_a_deleted_runs_id_is_never_given_to_another(tmp_path) -> None:
    from app.db.models import RunRow
    from app.db.session import make_session_factory
    from app.runs import create_run, delete_run
    from app.schemas.runs import RunCreate
    from app.settings import Settings

    url = f"sqlite:///{tmp_path / 'h.db'}"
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
        delete_run(s, run)  # the newest run: its id used to come back
    with factory.begin() as s:
        again = create_run(s, new, Settings()).id
    engine.dispose()
    assert ids == [1, 2] and again == 3


def test_downgrade_removes_the_schema(tmp_path) -> None:
    from alembic import command

    from app.db.migrate import alembic_config

    url = f"sqlite:///{tmp_path / 'h.db'}"
    upgrade(url)
    command.downgrade(alembic_config(url), "base")
    assert set(inspect(make_engine(url)).get_table_names()) <= {"alembic_version"}
    assert current(url) is None


def test_sqlite_connections_use_wal_and_a_busy_timeout(tmp_path) -> None:
    engine = make_engine(f"sqlite:///{tmp_path / 'h.db'}", busy_timeout_ms=1234)
    with engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA busy_timeout")).scalar() == 1234
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
    engine.dispose()


def test_db_upgrade_command(tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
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
