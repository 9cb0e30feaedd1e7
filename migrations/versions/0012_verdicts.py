"""Results: the verdict (feasible, form only, layout only, infeasible) as a column the catalog filters on; a
result is ``feasible`` only when the physical model's structure stage found it sound.

Stored results are given their verdict from what they recorded, and a result that was called feasible with no
structural verdict (the linear sketch model, a form-stage evaluation) becomes ``form only``, its ``feasible``
false, in the column and in its metrics: ``feasible`` is a promise that the shell would stand.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-21
"""

import json

import sqlalchemy as sa
from alembic import op

revision = "0012"
down_revision = "0011"
branch_labels = None
depends_on = None

BATCH = 2000

results = sa.table("results", sa.column("id", sa.Integer), sa.column("metrics", sa.JSON),
                   sa.column("feasible", sa.Boolean), sa.column("verdict", sa.String(16)),
                   sa.column("stage", sa.String(16)), sa.column("structurally_sound", sa.Boolean))


def _verdict(feasible: bool | None, stage: str | None, sound: bool | None) -> str | None:
    """The verdict of a stored result, from its columns (the rules of core.shell.evaluation.verdict; the
    linear model's structure stage was never sound, so a sound structure stage is the physical model's)."""
    if feasible is None:
        return None
    if not feasible:
        return "infeasible"
    if stage in ("pattern", "fabrication"):
        return "layout only"
    if stage == "structure" and sound is True:
        return "feasible"
    return "form only"


def upgrade() -> None:
    with op.batch_alter_table("results") as batch:
        batch.add_column(sa.Column("verdict", sa.String(16), nullable=True))
        batch.create_index("ix_results_verdict_apex", ["verdict", "apex_height"])
    bind = op.get_bind()
    last = 0
    while True:
        rows = bind.execute(sa.select(results.c.id, results.c.metrics, results.c.feasible, results.c.stage,
                                      results.c.structurally_sound)
                            .where(results.c.id > last).order_by(results.c.id).limit(BATCH)).all()
        if not rows:
            break
        for rid, metrics, feasible, stage, sound in rows:
            metrics = json.loads(metrics) if isinstance(metrics, str) else dict(metrics or {})
            verdict = _verdict(feasible, stage, sound)
            if verdict is None:
                continue
            metrics.update(verdict=verdict, feasible=verdict == "feasible")
            bind.execute(results.update().where(results.c.id == rid)
                         .values(verdict=verdict, feasible=verdict == "feasible", metrics=metrics))
        last = rows[-1][0]


def downgrade() -> None:
    with op.batch_alter_table("results") as batch:
        batch.drop_index("ix_results_verdict_apex")
        batch.drop_column("verdict")
