"""Jobs and sweeps in the catalog: submit (a sweep expands into its points), status, progress."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session

from core.engine.solver import SOLVER_VERSION
from core.explore.sampling import sample
from core.shell.design import Design
from service.store.models import Job, JobStatus, Result, Sweep
from service.store.queue import enqueue, enqueue_invalid
from service.store.requests import INTEGER_FIELDS, CatalogError, sweep_errors

__all__ = ["iso", "job_status", "submit_design", "submit_sweep", "sweep_count", "sweep_progress"]


def submit_design(session: Session, design: Design) -> Job:
    return enqueue(session, design.model_dump(mode="json"))


def submit_sweep(session: Session, base: Design, vary: dict[str, list[float]], method: str, n: int,
                 seed: int, max_points: int) -> Sweep:
    errors = sweep_errors(vary, n, max_points)
    if errors:
        raise CatalogError(errors)
    points = sample({k: (float(v[0]), float(v[1])) for k, v in vary.items()}, method=method,  # type: ignore[arg-type]
                    n=n, seed=seed, integer=INTEGER_FIELDS)
    base_params = base.model_dump(mode="json")
    sweep = Sweep(spec={"base": base_params, "vary": vary, "method": method, "n": n, "seed": seed}, n=len(points))
    session.add(sweep)
    session.flush()
    for point in points:
        params = {**base_params, **point}
        try:
            design = Design.model_validate(params)
        except ValidationError as exc:
            # inside the ranges but not a consistent design: recorded as a failed point, with why
            reason = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'design'}: {e['msg']}" for e in exc.errors())
            enqueue_invalid(session, params, f"invalid design: {reason}", sweep_id=sweep.id)
            continue
        enqueue(session, design.model_dump(mode="json"), sweep_id=sweep.id)
    return sweep


def iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def job_status(session: Session, job_id: int) -> dict[str, Any] | None:
    job = session.get(Job, job_id)
    if job is None:
        return None
    result_id = session.scalar(select(Result.id).where(Result.design_id == job.design_id,
                                                       Result.solver_version == SOLVER_VERSION))
    return {"id": job.id, "status": job.status, "design_id": job.design_id, "sweep_id": job.sweep_id,
            "attempts": job.attempts, "error": job.error, "created_at": iso(job.created_at),
            "started_at": iso(job.started_at), "finished_at": iso(job.finished_at),
            "result": f"/api/v1/shells/{result_id}" if result_id is not None and job.status == JobStatus.DONE else None}


def sweep_progress(session: Session, sweep_id: int) -> dict[str, Any] | None:
    sweep = session.get(Sweep, sweep_id)
    if sweep is None:
        return None
    counts = dict(session.execute(select(Job.status, func.count()).where(Job.sweep_id == sweep_id)
                                  .group_by(Job.status)).all())
    feasible = session.scalar(
        select(func.count()).select_from(Job).join(Result, and_(Result.design_id == Job.design_id,
                                                                Result.solver_version == SOLVER_VERSION))
        .where(Job.sweep_id == sweep_id, Job.status == JobStatus.DONE, Result.feasible.is_(True))) or 0
    done = counts.get(JobStatus.DONE, 0)
    failed = counts.get(JobStatus.FAILED, 0)
    created = sweep.created_at if sweep.created_at.tzinfo else sweep.created_at.replace(tzinfo=UTC)
    last = session.scalar(select(func.max(Job.finished_at)).where(Job.sweep_id == sweep_id))
    if last is not None and last.tzinfo is None:
        last = last.replace(tzinfo=UTC)
    elapsed = max(((last or datetime.now(UTC)) - created).total_seconds(), 1e-3)
    rate = done / elapsed if done else 0.0  # computed designs; invalid points fail at once
    left = sweep.n - done - failed
    return {"id": sweep.id, "n": sweep.n, "queued": counts.get(JobStatus.QUEUED, 0),
            "running": counts.get(JobStatus.RUNNING, 0), "done": done, "failed": failed,
            "feasible": int(feasible), "rate_per_s": rate,
            "eta_s": 0.0 if not left else (left / rate if rate > 0 else None)}


def sweep_count(session: Session) -> int:
    """How many sweeps the catalog holds."""
    return int(session.scalar(select(func.count()).select_from(Sweep)) or 0)
