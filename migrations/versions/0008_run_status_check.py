"""A run's status is one of app.status.RunStatus: a CHECK constraint on ``runs.status``.

The statuses were declared three times (an enum, a Literal, an unused tuple) and nothing in
the database held a row to them; now the enum is the one declaration and the database
refuses any other value. Every stored status is one of them already (the state machine
writes only those), so the upgrade changes no row.

Revision ID: 0008
Revises: 0007
"""

from __future__ import annotations

from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None

# the statuses as of this revision (a later status needs a migration of its own)
_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled", "interrupted")


def upgrade() -> None:
    condition = f"status IN ({', '.join(repr(s) for s in _STATUSES)})"
    # SQLite rebuilds the table: keep its AUTOINCREMENT (migration 0003)
    with op.batch_alter_table("runs", table_kwargs={"sqlite_autoincrement": True}) as batch:
        batch.create_check_constraint("ck_runs_status", condition)


def downgrade() -> None:
    with op.batch_alter_table("runs", table_kwargs={"sqlite_autoincrement": True}) as batch:
        batch.drop_constraint("ck_runs_status", type_="check")
