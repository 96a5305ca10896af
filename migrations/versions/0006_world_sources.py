"""Stored world sources: a world uploaded as a file, not generated from a config and a seed.

``worlds`` held only generated worlds (config + seed). A world posted to ``/worlds`` (a
world file, a CEC-12 .evrp or an E-VRPTW instance) is a row too: ``seed`` is NULL (its edges
not given in the file are drawn with each run's own seed), ``source`` names its format
(``generated`` for the existing rows), ``name``, ``description``, ``text`` (the uploaded
file as sent) and ``warnings`` (the fields the import dropped) describe it. A run on it
refers to it by ``world_id`` like any run to its world.

Revision ID: 0006
Revises: 0005
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    big = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
    with op.batch_alter_table("worlds") as batch:
        batch.alter_column("seed", existing_type=big, nullable=True)
        batch.add_column(
            sa.Column("source", sa.String(16), nullable=False, server_default="generated")
        )
        batch.add_column(sa.Column("name", sa.String(200), nullable=True))
        batch.add_column(sa.Column("description", sa.Text(), nullable=True))
        batch.add_column(sa.Column("text", sa.Text(), nullable=True))
        batch.add_column(sa.Column("warnings", sa.JSON(), nullable=True))


def downgrade() -> None:
    op.execute("DELETE FROM worlds WHERE seed IS NULL")  # uploaded worlds have no seed
    big = sa.BigInteger().with_variant(sa.Integer(), "sqlite")
    with op.batch_alter_table("worlds") as batch:
        for column in ("warnings", "text", "description", "name", "source"):
            batch.drop_column(column)
        batch.alter_column("seed", existing_type=big, nullable=False)
