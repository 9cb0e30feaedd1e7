"""Owners: a campaign records the API key that queued it (only that key or an admin key may cancel it, and its
evaluations count against the key's quota); a sweep may be cancelled by its owner (``cancelled_at``).

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-21
"""

import sqlalchemy as sa
from alembic import op

revision = "0013"
down_revision = "0012"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("key_id", sa.Integer, nullable=True))
    with op.batch_alter_table("sweeps") as batch:
        batch.add_column(sa.Column("cancelled_at", sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("sweeps") as batch:
        batch.drop_column("cancelled_at")
    with op.batch_alter_table("campaigns") as batch:
        batch.drop_column("key_id")
