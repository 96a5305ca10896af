"""Level 0's record of each stored day: ``days.level0`` (JSON, NULL for earlier days).

An equivalence study (``hierctl study compare``) reads Level 0's quality per run (arrivals
below SOC_ref beyond tolerance, time rises with α̂ unchanged, LMPC fallbacks) from the
stored days, so each day keeps its counts and its eligible drives
(:func:`sim.quality.day_quality`). Days stored before this revision have none: their runs
report Level 0's quality as unknown, never as zero.

Revision ID: 0007
Revises: 0006
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("days") as batch:
        batch.add_column(sa.Column("level0", sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("days") as batch:
        batch.drop_column("level0")
