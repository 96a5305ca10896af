"""Studies: a named grid of runs (seeds × P_E × re-planning × world population).

``studies`` holds a study's spec (what it runs; its ``key`` is the sha256 of the spec, so the
same command finds the same study and resumes it) and ``study_runs`` links each cell
(population, seed, P_E, replan) to an ordinary run. A run may fill two cells of one study: a
world that needed no redraw is the same world in the ``all`` and ``conditioned``
populations, and its runs are shared instead of computed twice. Deleting a study deletes
its links (``ON DELETE CASCADE``); the service deletes its runs first.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    big = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
    op.create_table(
        "studies",
        sa.Column("id", big, primary_key=True),
        sa.Column("key", sa.String(64), nullable=False),
        sa.Column("spec", sa.JSON(), nullable=False),
        sa.Column("n_runs", big, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("key", name="uq_studies_key"),
        sqlite_autoincrement=True,
    )
    op.create_table(
        "study_runs",
        sa.Column("id", big, primary_key=True),
        sa.Column("study_id", big, sa.ForeignKey("studies.id", ondelete="CASCADE"), nullable=False),
        sa.Column("run_id", big, sa.ForeignKey("runs.id", ondelete="CASCADE"), nullable=False),
        sa.Column("population", sa.String(16), nullable=False),
        sa.Column("seed", big, nullable=False),
        sa.Column("p_e", sa.Float(), nullable=False),
        sa.Column("replan", sa.String(32), nullable=False),
        sa.UniqueConstraint(
            "study_id", "population", "seed", "p_e", "replan", name="uq_study_runs_cell"
        ),
    )
    op.create_index("ix_study_runs_run_id", "study_runs", ["run_id"])


def downgrade() -> None:
    op.drop_index("ix_study_runs_run_id", table_name="study_runs")
    op.drop_table("study_runs")
    op.drop_table("studies")
