"""The catalog schema (SQLAlchemy 2). Every change here is an Alembic migration too."""

from __future__ import annotations

from datetime import UTC, datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, deferred, mapped_column

from core.shell.scorecard import COLUMNS

__all__ = [
    "METRIC_COLUMNS", "ApiKey", "Base", "Campaign", "ClaimTurn", "CampaignEvaluation", "CampaignStatus", "Design",
    "EvaluationStatus", "Export", "ExportStatus", "Gradient", "Job", "JobStatus", "Result", "Sweep", "Worker",
    "WorkerRole",
]


def utcnow() -> datetime:
    return datetime.now(UTC)


class Base(DeclarativeBase):
    pass


class JobStatus(StrEnum):
    """A job's life: queued -> running (under a lease) -> done or failed; cancelled with its campaign."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class CampaignStatus(StrEnum):
    """A campaign's life: queued -> running (a driver holds it) -> done, failed or cancelled."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class EvaluationStatus(StrEnum):
    """One campaign evaluation: pending (its job is queued) -> done or failed."""

    PENDING = "pending"
    DONE = "done"
    FAILED = "failed"


class ExportStatus(StrEnum):
    """A knit export's life: queued -> running (a worker holds it under a lease) -> done (its file
    cached), failed, or cancelled (nobody asked for it any more)."""

    QUEUED = "queued"
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class WorkerRole(StrEnum):
    """What a process that heartbeats into ``workers`` does."""

    WORKER = "worker"
    DRIVER = "driver"


class Design(Base):
    __tablename__ = "designs"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    hash: Mapped[str] = mapped_column(String(64), unique=True)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Sweep(Base):
    __tablename__ = "sweeps"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    n: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expanded: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    """Points queued so far (of ``n``): a sweep is expanded in chunks after its request returns."""
    key_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    cancelled_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)  # migration 0013
    """When its owner cancelled it: no more of its points are queued, its queued jobs are cancelled."""
    """The API key that asked for it (per-key quotas); None from the command line."""


class Campaign(Base):
    """An optimization run: status queued / running / done / failed / cancelled; ``state`` is
    RBFOpt's pickled state after the latest iteration; a driver holds it under a lease."""

    __tablename__ = "campaigns"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(16), default=CampaignStatus.QUEUED)
    state: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    evaluations: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    best_value: Mapped[float | None] = mapped_column(Float, nullable=True)
    best_design_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    message: Mapped[str | None] = mapped_column(Text, nullable=True)
    key_id: Mapped[int | None] = mapped_column(Integer, nullable=True)  # migration 0013
    """The API key that queued it (its owner: only it or an admin key may cancel it); None from the command line."""
    driver_owner: Mapped[str | None] = mapped_column(String(100), nullable=True)
    driver_expires: Mapped[float | None] = mapped_column(Float, nullable=True)
    updated_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    __table_args__ = (Index("ix_campaigns_status", "status"),)


class CampaignEvaluation(Base):
    """One evaluation of a campaign, in the order the search asked for it; unique per design."""

    __tablename__ = "campaign_evaluations"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id"))
    seq: Mapped[int] = mapped_column(Integer)
    design_id: Mapped[int] = mapped_column(ForeignKey("designs.id"))
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"), nullable=True)
    point: Mapped[dict[str, Any]] = mapped_column(JSON)
    value: Mapped[float] = mapped_column(Float)
    raw: Mapped[float | None] = mapped_column(Float, nullable=True)
    status: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    __table_args__ = (
        UniqueConstraint("campaign_id", "design_id", name="uq_campaign_evaluation_design"),
        UniqueConstraint("campaign_id", "seq", name="uq_campaign_evaluation_seq"),
    )


class Job(Base):
    __tablename__ = "jobs"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    design_id: Mapped[int] = mapped_column(ForeignKey("designs.id"))
    sweep_id: Mapped[int | None] = mapped_column(ForeignKey("sweeps.id"), nullable=True)
    campaign_id: Mapped[int | None] = mapped_column(ForeignKey("campaigns.id"), nullable=True)
    status: Mapped[str] = mapped_column(String(16), default=JobStatus.QUEUED)
    priority: Mapped[int] = mapped_column(Integer, default=0)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    lease_owner: Mapped[str | None] = mapped_column(String(100), nullable=True)
    lease_expires: Mapped[float | None] = mapped_column(Float, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    key_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    """The API key whose request queued it (per-key quotas); None from the command line or a campaign."""
    gradients: Mapped[list[str] | None] = mapped_column(JSON(none_as_null=True), nullable=True)  # migration 0015
    """The parameters whose gradients of every metric the job asked for (None: none)."""
    __table_args__ = (
        Index("ix_jobs_claim", "status", "priority", "id"),
        Index("ix_jobs_sweep", "sweep_id", "status"),
        Index("ix_jobs_key", "key_id", "status"),
        Index("ix_jobs_owner_claim", "status", "key_id", "priority", "id"),  # migration 0014
    )


METRIC_COLUMNS: dict[str, type] = COLUMNS
"""Metrics stored as columns (filterable, sortable), from the score card (core.shell.scorecard); all of
them are in ``metrics`` too. The ``Result`` columns below match it (tests/unit/test_scorecard.py)."""


class Result(Base):
    __tablename__ = "results"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    design_id: Mapped[int] = mapped_column(ForeignKey("designs.id"))
    solver_version: Mapped[str] = mapped_column(String(32))
    status: Mapped[str] = mapped_column(String(32))
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    form: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    feasible: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    verdict: Mapped[str | None] = mapped_column(String(16), nullable=True)  # migration 0012
    converged: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    stable: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    above_ground: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    fabricable: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    residual_rel: Mapped[float | None] = mapped_column(Float, nullable=True)
    solve_ms: Mapped[float | None] = mapped_column(Float, nullable=True)
    apex_height: Mapped[float | None] = mapped_column(Float, nullable=True)
    footprint_diameter: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_opening_height: Mapped[float | None] = mapped_column(Float, nullable=True)
    curvature_wale: Mapped[float | None] = mapped_column(Float, nullable=True)
    curvature_course: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_stiffness_eigenvalue: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_strut_compression: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_cable_tension: Mapped[float | None] = mapped_column(Float, nullable=True)
    membrane_area: Mapped[float | None] = mapped_column(Float, nullable=True)
    petal_width: Mapped[float | None] = mapped_column(Float, nullable=True)
    n_struts: Mapped[int | None] = mapped_column(Integer, nullable=True)
    n_feet: Mapped[int | None] = mapped_column(Integer, nullable=True)
    max_pockets_per_course: Mapped[int | None] = mapped_column(Integer, nullable=True)
    pocket_intersections: Mapped[int | None] = mapped_column(Integer, nullable=True)
    n_knit_sections: Mapped[int | None] = mapped_column(Integer, nullable=True)
    pocket_overlaps: Mapped[int | None] = mapped_column(Integer, nullable=True)
    # the structure stage (migration 0005)
    stage: Mapped[str | None] = mapped_column(String(16), nullable=True)
    structurally_sound: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    load_cases_converged: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    max_strut_utilization: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_membrane_utilization: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_pocket_utilization: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_displacement: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_uplift: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_foot_horizontal: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_footing_utilization: Mapped[float | None] = mapped_column(Float, nullable=True)  # migration 0011
    slack_fraction: Mapped[float | None] = mapped_column(Float, nullable=True)
    load_factor: Mapped[float | None] = mapped_column(Float, nullable=True)
    sag_self_weight: Mapped[float | None] = mapped_column(Float, nullable=True)
    overhang_diameter: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_opening_clear_width: Mapped[float | None] = mapped_column(Float, nullable=True)
    # the membrane's resolution level and its discretization error (migration 0010)
    membrane_resolution: Mapped[float | None] = mapped_column(Float, nullable=True)
    membrane_nodes: Mapped[int | None] = mapped_column(Integer, nullable=True)
    max_knit_tension: Mapped[float | None] = mapped_column(Float, nullable=True)
    apex_height_error: Mapped[float | None] = mapped_column(Float, nullable=True)
    min_opening_height_error: Mapped[float | None] = mapped_column(Float, nullable=True)
    max_knit_tension_error: Mapped[float | None] = mapped_column(Float, nullable=True)
    __table_args__ = (
        UniqueConstraint("design_id", "solver_version", name="uq_results_design_solver"),
        Index("ix_results_feasible_apex", "feasible", "apex_height"),
        Index("ix_results_verdict_apex", "verdict", "apex_height"),
        Index("ix_results_opening", "min_opening_height"),
        Index("ix_results_petal_width", "petal_width"),
        Index("ix_results_sound_apex", "structurally_sound", "apex_height"),
    )


class Gradient(Base):
    """The gradients of a result's metrics with respect to a set of parameters (migration 0015), once per design,
    solver version and parameter set: ``core.explore.gradients.Gradients.as_json``, or why there are none."""

    __tablename__ = "gradients"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    design_id: Mapped[int] = mapped_column(ForeignKey("designs.id"))
    solver_version: Mapped[str] = mapped_column(String(32))
    parameters: Mapped[str] = mapped_column(String(2000))
    """The parameters, sorted and joined by commas (the key)."""
    payload: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    __table_args__ = (UniqueConstraint("design_id", "solver_version", "parameters", name="uq_gradients_key"),)


class Worker(Base):
    """A worker or campaign driver process, as last seen (its heartbeat)."""

    __tablename__ = "workers"
    owner: Mapped[str] = mapped_column(String(100), primary_key=True)
    role: Mapped[str] = mapped_column(String(16))
    last_seen: Mapped[float] = mapped_column(Float)
    __table_args__ = (Index("ix_workers_last_seen", "last_seen"),)


class ClaimTurn(Base):
    """When an owner's waiting jobs were last claimed (key 0: work queued without a key): the queue serves the
    owners with waiting work in turn, the one served longest ago first (migration 0014)."""

    __tablename__ = "claim_turns"
    key_id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    last_claim: Mapped[float] = mapped_column(Float)


class ApiKey(Base):
    __tablename__ = "api_keys"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    scope: Mapped[str] = mapped_column(String(16), default="write", server_default="write")
    """read (catalog and exports), write (also queue and cancel work) or admin (everything)."""
    expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)


class Export(Base):
    """A knit export of a shell as queued work, then its cached file: one row per shell, options and
    solver version (``cache_key``). ``wanted_at`` is when a client last asked for it (request or
    poll): a running export nobody has asked about for ``export_abandon_seconds`` is cancelled."""

    __tablename__ = "exports"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    cache_key: Mapped[str] = mapped_column(String(64), unique=True)
    shell_id: Mapped[int] = mapped_column(ForeignKey("results.id"))
    solver_version: Mapped[str] = mapped_column(String(32))
    options: Mapped[dict[str, Any]] = mapped_column(JSON)
    status: Mapped[str] = mapped_column(String(16), default=ExportStatus.QUEUED)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    stage: Mapped[str | None] = mapped_column(Text, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    lease_owner: Mapped[str | None] = mapped_column(String(100), nullable=True)
    lease_expires: Mapped[float | None] = mapped_column(Float, nullable=True)
    wanted_at: Mapped[float] = mapped_column(Float)
    key_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    filename: Mapped[str | None] = mapped_column(String(200), nullable=True)
    media_type: Mapped[str | None] = mapped_column(String(100), nullable=True)
    check: Mapped[str | None] = mapped_column(String(16), nullable=True)
    """The knitout check's verdict: passed, failed, skipped or not run."""
    size: Mapped[int | None] = mapped_column(Integer, nullable=True)
    content: Mapped[bytes | None] = deferred(mapped_column(LargeBinary, nullable=True))
    used_at: Mapped[float | None] = mapped_column(Float, nullable=True)  # migration 0014
    """When the file was last served or asked for: the cache evicts the least recently used first."""
    __table_args__ = (Index("ix_exports_claim", "status", "id"), Index("ix_exports_used", "status", "used_at"))
