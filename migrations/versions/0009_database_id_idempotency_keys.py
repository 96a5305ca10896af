"""The database's identity, and the Idempotency-Key of each create request.

``database_identity`` holds one row: a random id drawn when the database was created (or
upgraded to this revision). The server hands it to each run task with the database URL,
and a worker whose connection reaches a database with another id (``localhost`` that is
another host's server, a relative SQLite path in another directory) refuses the task
instead of writing a run's history elsewhere (app/execution/runner.py).

``idempotency_keys`` remembers the ``Idempotency-Key`` of a ``POST /runs`` or
``POST /studies`` with a hash of its body and what it created: a retried request gets that
resource back instead of creating a second one (app/idempotency.py). A key goes with its
run or study (``ON DELETE CASCADE``).

Revision ID: 0009
Revises: 0008
"""

from __future__ import annotations

import uuid
from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    big = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
    identity = op.create_table(
        "database_identity",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
    )
    now = datetime.now(UTC)
    if op.get_bind().dialect.name == "sqlite":  # naive UTC text, as app.db.models stores it
        now = now.replace(tzinfo=None)
    op.bulk_insert(identity, [{"id": uuid.uuid4().hex, "created_at": now}])
    op.create_table(
        "idempotency_keys",
        sa.Column("id", big, primary_key=True),
        sa.Column("endpoint", sa.String(32), nullable=False),
        sa.Column("key", sa.String(255), nullable=False),
        sa.Column("request_hash", sa.String(64), nullable=False),
        sa.Column("run_id", big, sa.ForeignKey("runs.id", ondelete="CASCADE"), nullable=True),
        sa.Column("study_id", big, sa.ForeignKey("studies.id", ondelete="CASCADE"), nullable=True),
        sa.Column("status", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("endpoint", "key", name="uq_idempotency_keys_endpoint_key"),
    )
    op.create_index("ix_idempotency_keys_run_id", "idempotency_keys", ["run_id"])
    op.create_index("ix_idempotency_keys_study_id", "idempotency_keys", ["study_id"])


def downgrade() -> None:
    op.drop_index("ix_idempotency_keys_study_id", table_name="idempotency_keys")
    op.drop_index("ix_idempotency_keys_run_id", table_name="idempotency_keys")
    op.drop_table("idempotency_keys")
    op.drop_table("database_identity")
