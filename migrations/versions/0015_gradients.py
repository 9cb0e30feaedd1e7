"""Gradients through the queue: a job may ask for the gradients of every metric with respect to parameters
(``jobs.gradients``), and the worker stores them once per design, solver version and parameter set (``gradients``).

Revision ID: 0015
Revises: 0014
Create Date: 2026-12-22
"""

import sqlalchemy as sa
from alembic import op

revision = "0015"
down_revision = "0014"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("gradients", sa.JSON, nullable=True))
    op.create_table(
        "gradients",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("design_id", sa.Integer, sa.ForeignKey("designs.id"), nullable=False),
        sa.Column("solver_version", sa.String(32), nullable=False),
        sa.Column("parameters", sa.String(2000), nullable=False),
        sa.Column("payload", sa.JSON, nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("design_id", "solver_version", "parameters", name="uq_gradients_key"),
    )


def downgrade() -> None:
    op.drop_table("gradients")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("gradients")
