"""Campaigns as first-class runs: status, progress, the driver's lease, and one row per evaluation.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-12
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("evaluations", sa.Integer, nullable=False, server_default="0"))
        batch.add_column(sa.Column("best_value", sa.Float, nullable=True))
        batch.add_column(sa.Column("best_design_id", sa.Integer, nullable=True))
        batch.add_column(sa.Column("message", sa.Text, nullable=True))
        batch.add_column(sa.Column("driver_owner", sa.String(100), nullable=True))
        batch.add_column(sa.Column("driver_expires", sa.Float, nullable=True))
        batch.add_column(sa.Column("updated_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True))
    op.create_table(
        "campaign_evaluations",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("campaign_id", sa.Integer, sa.ForeignKey("campaigns.id"), nullable=False),
        sa.Column("seq", sa.Integer, nullable=False),
        sa.Column("design_id", sa.Integer, sa.ForeignKey("designs.id"), nullable=False),
        sa.Column("job_id", sa.Integer, sa.ForeignKey("jobs.id"), nullable=True),
        sa.Column("point", sa.JSON, nullable=False),
        sa.Column("value", sa.Float, nullable=False),
        sa.Column("raw", sa.Float, nullable=True),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.UniqueConstraint("campaign_id", "design_id", name="uq_campaign_evaluation_design"),
        sa.UniqueConstraint("campaign_id", "seq", name="uq_campaign_evaluation_seq"),
    )
    op.create_index("ix_campaigns_status", "campaigns", ["status"])


def downgrade() -> None:
    op.drop_index("ix_campaigns_status", "campaigns")
    op.drop_table("campaign_evaluations")
    with op.batch_alter_table("campaigns") as batch:
        for col in ("finished_at", "updated_at", "driver_expires", "driver_owner", "message", "best_design_id",
                    "best_value", "evaluations"):
            batch.drop_column(col)
