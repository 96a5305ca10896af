"""Index edge bounds by (run, edge, day): GET /runs/{id}/edges picks each edge's latest day.

Replaces ix_edge_bounds_run_edge (run_id, i, j), a prefix of the new one. On a 365-day run
with 990 edges the latest-per-edge query takes ~0.1 s with it against ~0.5 s without
(docs/service.md).

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("edge_bounds") as batch_op:
        batch_op.drop_index("ix_edge_bounds_run_edge")
        batch_op.create_index("ix_edge_bounds_run_edge_day", ["run_id", "i", "j", "day"])


def downgrade() -> None:
    with op.batch_alter_table("edge_bounds") as batch_op:
        batch_op.drop_index("ix_edge_bounds_run_edge_day")
        batch_op.create_index("ix_edge_bounds_run_edge", ["run_id", "i", "j"])
