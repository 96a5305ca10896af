"""Time-zone aware timestamps, 64-bit integers on PostgreSQL, and the runs' lease columns.

PostgreSQL: every ``TIMESTAMP`` column becomes ``TIMESTAMP WITH TIME ZONE`` (the stored
values were naive UTC: ``USING col AT TIME ZONE 'UTC'``), and every ``INTEGER`` holding an
id, seed, day, vehicle, node or count becomes ``BIGINT``, with the id sequences: the API
accepts them up to 2^63 − 1, where PostgreSQL's INTEGER ends at 2^31 − 1 (a lookup of a
larger id was an error, not a 404; a seed above it could not be stored). One ``ALTER TABLE``
per table, so each table is rewritten once. SQLite: its integers are 64-bit already and its
timestamps stay naive UTC text (``UTCDateTime`` in app/db/models.py reads them as UTC), so
existing files need no change there.

Both: ``runs`` gains what the lease-based executor needs: ``lease_expires_at`` (renewed by
the worker executing the run), ``day_started_at`` (when the day in progress began),
``worker`` (the Dask address of that worker), ``generation`` (bumped each time the run is
queued) and ``attempt`` (claims in this generation). SQLite adds the columns in place; the
downgrade drops them by copying the table (batch mode), keeping AUTOINCREMENT (0003).

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

# PostgreSQL only: per table, the INTEGER columns that become BIGINT (runs.worker_pid stays:
# a pid) and the TIMESTAMP columns that become TIMESTAMP WITH TIME ZONE
BIGINT_COLUMNS = {
    "worlds": ["id", "seed", "n_nodes"],
    "runs": ["id", "world_id", "seed", "first_day", "last_day", "days_done", "continue_from_id"],
    "days": [
        "id",
        "run_id",
        "day",
        "customers_planned",
        "customers_served",
        "failures",
        "stranded",
        "replans",
    ],
    "vehicle_days": ["id", "run_id", "day", "vehicle", "customers_planned", "customers_served"],
    "plans": ["id", "run_id", "day", "vehicle", "seq"],
    "plan_stops": ["id", "plan_id", "seq", "node"],
    "traces": ["id", "run_id", "day", "vehicle", "n_steps"],
    "edge_observations": [
        "id",
        "run_id",
        "day",
        "vehicle",
        "i",
        "j",
        "from_node",
        "to_node",
        "source_run_id",
    ],
    "edge_bounds": ["id", "run_id", "day", "i", "j", "count"],
    "events": ["id", "run_id", "day"],
}
TIMESTAMP_COLUMNS = {
    "worlds": ["created_at"],
    "runs": ["created_at", "started_at", "finished_at", "updated_at"],
    "days": ["finished_at"],
    "events": ["created_at"],
}


def _postgresql_types(aware: bool) -> None:
    """Integers to BIGINT and timestamps to WITH TIME ZONE (``aware``), or back."""
    int_type = "BIGINT" if aware else "INTEGER"
    ts_type = "TIMESTAMP WITH TIME ZONE" if aware else "TIMESTAMP WITHOUT TIME ZONE"
    for table in BIGINT_COLUMNS.keys() | TIMESTAMP_COLUMNS.keys():
        clauses = [f'ALTER COLUMN "{c}" TYPE {int_type}' for c in BIGINT_COLUMNS.get(table, [])]
        # naive UTC -> that instant; and back: the instant's UTC wall time
        clauses += [
            f'ALTER COLUMN "{c}" TYPE {ts_type} USING "{c}" AT TIME ZONE \'UTC\''
            for c in TIMESTAMP_COLUMNS.get(table, [])
        ]
        op.execute(f'ALTER TABLE "{table}" ' + ", ".join(clauses))
        if "id" in BIGINT_COLUMNS.get(table, []):
            # SERIAL's sequence is AS integer: it would stop at 2^31 − 1 all the same
            op.execute(
                f"DO $$ BEGIN EXECUTE format('ALTER SEQUENCE %s AS {int_type.lower()}', "
                f"pg_get_serial_sequence('{table}', 'id')); END $$"
            )


def upgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        _postgresql_types(aware=True)
    with op.batch_alter_table("runs", table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        batch_op.add_column(sa.Column("lease_expires_at", sa.DateTime(timezone=True)))
        batch_op.add_column(sa.Column("day_started_at", sa.DateTime(timezone=True)))
        batch_op.add_column(sa.Column("worker", sa.String(length=255)))
        batch_op.add_column(
            sa.Column("generation", sa.Integer(), nullable=False, server_default="0")
        )
        batch_op.add_column(sa.Column("attempt", sa.Integer(), nullable=False, server_default="0"))


def downgrade() -> None:
    with op.batch_alter_table("runs", table_kwargs={"sqlite_autoincrement": True}) as batch_op:
        for name in ("attempt", "generation", "worker", "day_started_at", "lease_expires_at"):
            batch_op.drop_column(name)
    if op.get_bind().dialect.name == "postgresql":
        _postgresql_types(aware=False)
