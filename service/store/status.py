"""What the service is doing: the latest runs, and health (queue depth, workers and drivers seen)."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from service.store.campaigns import campaign_status
from service.store.jobs import sweep_progress
from service.store.models import Campaign, Export, ExportStatus, Job, JobStatus, Sweep, Worker, WorkerRole

__all__ = ["ALIVE_SECONDS", "health", "list_runs"]

ALIVE_SECONDS = 60.0
"""A worker or driver whose last heartbeat is older than this is not counted, s."""


def list_runs(session: Session, limit: int = 20) -> dict[str, Any]:
    """The latest sweeps (with progress) and campaigns (with status), newest first."""
    sweeps = session.scalars(select(Sweep.id).order_by(Sweep.id.desc()).limit(limit)).all()
    campaigns = session.scalars(select(Campaign.id).order_by(Campaign.id.desc()).limit(limit)).all()
    return {"sweeps": [sweep_progress(session, s) for s in sweeps],
            "campaigns": [campaign_status(session, c) for c in campaigns]}


def health(session: Session) -> dict[str, Any]:
    queued = session.scalar(select(func.count()).select_from(Job).where(Job.status == JobStatus.QUEUED)) or 0
    running = session.scalar(select(func.count()).select_from(Job).where(Job.status == JobStatus.RUNNING)) or 0
    since = datetime.now(UTC) - timedelta(minutes=1)
    alive = time.time() - ALIVE_SECONDS
    seen = Worker.last_seen > alive
    owners = session.scalars(select(Worker.owner).where(seen, Worker.role == WorkerRole.WORKER)).all()
    drivers = session.scalar(
        select(func.count()).select_from(Worker).where(seen, Worker.role == WorkerRole.DRIVER)) or 0
    recent = session.scalar(select(func.count()).select_from(Job).where(Job.finished_at >= since)) or 0
    exports = dict(session.execute(select(Export.status, func.count()).where(
        Export.status.in_([ExportStatus.QUEUED, ExportStatus.RUNNING])).group_by(Export.status)).all())
    warnings = []
    waiting = queued + running + sum(exports.values())
    if waiting and not owners:
        warnings.append(f"no worker seen in the last {ALIVE_SECONDS:.0f} s while {waiting} jobs and exports "
                        "wait: start one with `knitshell worker`")
    return {"database": "ok", "status": "degraded" if warnings else "ok", "warnings": warnings,
            "queue_depth": int(queued), "running": int(running),
            "workers_seen": len(owners), "drivers_seen": int(drivers), "jobs_finished_last_minute": int(recent),
            "exports_queued": int(exports.get(ExportStatus.QUEUED, 0)),
            "exports_running": int(exports.get(ExportStatus.RUNNING, 0))}
