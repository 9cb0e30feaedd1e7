"""What the service is doing: the latest runs, and health (queue depth, workers and drivers seen)."""

from __future__ import annotations

import shutil
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from service.store.campaigns import campaign_status
from service.store.jobs import sweep_progress
from service.store.models import Campaign, Export, ExportStatus, Job, JobStatus, Sweep, Worker, WorkerRole

__all__ = ["ALIVE_SECONDS", "disk_free_mb", "health", "list_runs"]

ALIVE_SECONDS = 60.0
"""A worker or driver whose last heartbeat is older than this is not counted, s."""


def list_runs(session: Session, limit: int = 20, owner: int | None = None) -> dict[str, Any]:
    """The latest sweeps (with progress) and campaigns (with status), newest first; with ``owner``, only that
    key's."""
    sq, cq = select(Sweep.id), select(Campaign.id)
    if owner is not None:
        sq, cq = sq.where(Sweep.key_id == owner), cq.where(Campaign.key_id == owner)
    sweeps = session.scalars(sq.order_by(Sweep.id.desc()).limit(limit)).all()
    campaigns = session.scalars(cq.order_by(Campaign.id.desc()).limit(limit)).all()
    return {"sweeps": [sweep_progress(session, s) for s in sweeps],
            "campaigns": [campaign_status(session, c) for c in campaigns]}


def disk_free_mb(path: Path | None) -> float | None:
    """Free space of the file system holding ``path`` (the embedded catalog's folder), MB; None when unknown
    (PostgreSQL's own disk is the server's to watch)."""
    if path is None:
        return None
    folder = path if path.is_dir() else path.parent
    try:
        return shutil.disk_usage(folder).free / 2**20
    except OSError:
        return None


def health(session: Session, catalog: Path | None = None, min_free_mb: float = 200.0) -> dict[str, Any]:
    """Queue, workers and exports; ``status`` degraded with a warning for each problem: work waiting and no
    worker seen, or the disk of the embedded catalog (``catalog``) below ``min_free_mb`` free (a worker that is
    alive but cannot write is not seen: both warnings say so)."""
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
    free = disk_free_mb(catalog)
    full = free is not None and free < min_free_mb
    if full:
        warnings.append(f"the disk holding the catalog ({catalog}) has {free:.0f} MB free, below "
                        f"{min_free_mb:g} MB: writes (results, heartbeats, exports) fail or soon will; free space")
    waiting = queued + running + sum(exports.values())
    if waiting and not owners:
        warnings.append(f"no worker seen in the last {ALIVE_SECONDS:.0f} s while {waiting} jobs and exports "
                        "wait: " + ("a worker that cannot write its heartbeat to the full disk is not seen either"
                                    if full else "start one with `knitshell worker`"))
    return {"database": "ok", "status": "degraded" if warnings else "ok", "warnings": warnings,
            "disk_free_mb": None if free is None else round(free, 1),
            "queue_depth": int(queued), "running": int(running),
            "workers_seen": len(owners), "drivers_seen": int(drivers), "jobs_finished_last_minute": int(recent),
            "exports_queued": int(exports.get(ExportStatus.QUEUED, 0)),
            "exports_running": int(exports.get(ExportStatus.RUNNING, 0))}
