"""Fair and bounded: an export records when its file was last used (``used_at``, the cache's least-recently-used
eviction), and the queue's claim reads each owner's waiting jobs in priority order from its own index
(round-robin across keys, ``claim_turns`` recording when each owner was last served).

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-21
"""

import sqlalchemy as sa
from alembic import op

revision = "0014"
down_revision = "0013"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("exports") as batch:
        batch.add_column(sa.Column("used_at", sa.Float, nullable=True))
    op.create_index("ix_exports_used", "exports", ["status", "used_at"])
    op.create_index("ix_jobs_owner_claim", "jobs", ["status", "key_id", "priority", "id"])
    op.create_table("claim_turns", sa.Column("key_id", sa.Integer, primary_key=True, autoincrement=False),
                    sa.Column("last_claim", sa.Float, nullable=False))


def downgrade() -> None:
    op.drop_table("claim_turns")
    op.drop_index("ix_jobs_owner_claim", table_name="jobs")
    op.drop_index("ix_exports_used", table_name="exports")
    with op.batch_alter_table("exports") as batch:
        batch.drop_column("used_at")
