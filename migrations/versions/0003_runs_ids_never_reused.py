"""Run ids are never reused: SQLite's runs table gets AUTOINCREMENT.

Without it SQLite hands out max(id) + 1, so deleting the newest run gave its id to the next
one, and a stored link, a bookmark or a script holding that id then showed another run.
PostgreSQL's sequences never reuse ids: nothing to do there.

SQLite cannot add AUTOINCREMENT in place: the table is copied (batch mode). Alembic's own
connection has foreign keys off (the service's engine turns them on), so dropping the old
table cascades to nothing; the child tables refer to ``runs`` by name and keep every row.
The sequence starts at the highest id stored, so an id deleted before this upgrade may
still come back once; none after.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def _recreate_runs(autoincrement: bool) -> None:
    if op.get_bind().dialect.name != "sqlite":
        return
    fks = op.get_bind().exec_driver_sql("PRAGMA foreign_keys").scalar()
    assert not fks, "0003 copies the runs table: run it with foreign keys off (alembic's default)"
    with op.batch_alter_table(
        "runs", recreate="always", table_kwargs={"sqlite_autoincrement": autoincrement}
    ):
        pass


def upgrade() -> None:
    _recreate_runs(True)


def downgrade() -> None:
    _recreate_runs(False)
