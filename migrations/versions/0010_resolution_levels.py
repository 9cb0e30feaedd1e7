"""Results: the membrane's resolution level (target edge length, node count) and the discretization
error estimates of a resolution level's metrics, as columns the catalog filters on.

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None

FLOATS = ("membrane_resolution", "max_knit_tension", "apex_height_error", "min_opening_height_error",
          "max_knit_tension_error")


def upgrade() -> None:
    with op.batch_alter_table("results") as batch:
        for name in FLOATS:
            batch.add_column(sa.Column(name, sa.Float, nullable=True))
        batch.add_column(sa.Column("membrane_nodes", sa.Integer, nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("results") as batch:
        for name in (*FLOATS, "membrane_nodes"):
            batch.drop_column(name)
