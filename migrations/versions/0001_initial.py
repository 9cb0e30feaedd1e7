"""The catalog: designs, sweeps, campaigns, jobs, results, API keys.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

METRICS = {
    "feasible": sa.Boolean, "converged": sa.Boolean, "stable": sa.Boolean, "above_ground": sa.Boolean,
    "fabricable": sa.Boolean, "residual_rel": sa.Float, "solve_ms": sa.Float, "apex_height": sa.Float,
    "footprint_diameter": sa.Float, "min_opening_height": sa.Float, "curvature_wale": sa.Float,
    "curvature_course": sa.Float, "min_stiffness_eigenvalue": sa.Float, "max_strut_compression": sa.Float,
    "max_cable_tension": sa.Float, "membrane_area": sa.Float, "petal_width": sa.Float, "n_struts": sa.Integer,
    "n_feet": sa.Integer, "max_pockets_per_course": sa.Integer, "pocket_intersections": sa.Integer,
    "n_knit_sections": sa.Integer,
}


def _created() -> sa.Column:
    return sa.Column("created_at", sa.DateTime(timezone=True), nullable=False)


def upgrade() -> None:
    op.create_table(
        "designs",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("hash", sa.String(64), nullable=False, unique=True),
        sa.Column("params", sa.JSON, nullable=False),
        _created(),
    )
    op.create_table(
        "sweeps",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("spec", sa.JSON, nullable=False),
        sa.Column("n", sa.Integer, nullable=False),
        _created(),
    )
    op.create_table(
        "campaigns",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("spec", sa.JSON, nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("state", sa.LargeBinary, nullable=True),
        _created(),
    )
    op.create_table(
        "jobs",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("design_id", sa.Integer, sa.ForeignKey("designs.id"), nullable=False),
        sa.Column("sweep_id", sa.Integer, sa.ForeignKey("sweeps.id"), nullable=True),
        sa.Column("campaign_id", sa.Integer, sa.ForeignKey("campaigns.id"), nullable=True),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("priority", sa.Integer, nullable=False),
        sa.Column("attempts", sa.Integer, nullable=False),
        sa.Column("lease_owner", sa.String(100), nullable=True),
        sa.Column("lease_expires", sa.Float, nullable=True),
        sa.Column("error", sa.Text, nullable=True),
        _created(),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
    )
    op.create_index("ix_jobs_claim", "jobs", ["status", "priority", "id"])
    op.create_index("ix_jobs_sweep", "jobs", ["sweep_id", "status"])
    op.create_table(
        "results",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("design_id", sa.Integer, sa.ForeignKey("designs.id"), nullable=False),
        sa.Column("solver_version", sa.String(32), nullable=False),
        sa.Column("status", sa.String(32), nullable=False),
        sa.Column("metrics", sa.JSON, nullable=False),
        sa.Column("form", sa.LargeBinary, nullable=True),
        _created(),
        *[sa.Column(name, kind, nullable=True) for name, kind in METRICS.items()],
        sa.UniqueConstraint("design_id", "solver_version", name="uq_results_design_solver"),
    )
    op.create_index("ix_results_feasible_apex", "results", ["feasible", "apex_height"])
    op.create_index("ix_results_opening", "results", ["min_opening_height"])
    op.create_index("ix_results_petal_width", "results", ["petal_width"])
    op.create_table(
        "api_keys",
        sa.Column("id", sa.Integer, primary_key=True),
        sa.Column("name", sa.String(100), nullable=False),
        sa.Column("hash", sa.String(64), nullable=False, unique=True),
        _created(),
    )


def downgrade() -> None:
    op.drop_table("api_keys")
    op.drop_index("ix_results_petal_width", table_name="results")
    op.drop_index("ix_results_opening", table_name="results")
    op.drop_index("ix_results_feasible_apex", table_name="results")
    op.drop_table("results")
    op.drop_index("ix_jobs_sweep", table_name="jobs")
    op.drop_index("ix_jobs_claim", table_name="jobs")
    op.drop_table("jobs")
    op.drop_table("campaigns")
    op.drop_table("sweeps")
    op.drop_table("designs")
