"""Jobs and sweeps in the catalog: submit (a sweep expands into its points), status, progress."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError
from sqlalchemy import Engine, and_, func, select, update
from sqlalchemy.orm import Session

from core.explore.sampling import sample
from core.shell.design import Design
from core.versions import SOLVER_VERSION
from service.store.models import ApiKey, Gradient, Job, JobStatus, Result, Sweep
from service.store.queue import enqueue, enqueue_invalid, gradient_key
from service.store.requests import (
    INTEGER_FIELDS,
    CatalogError,
    QuotaExceeded,
    check_owner,
    gradient_errors,
    sweep_errors,
)

__all__ = ["EXPAND_BACKLOG", "QuotaExceeded", "cancel_sweep", "check_quota", "expand_sweeps", "iso", "job_status",
           "retry_job", "submit_design", "submit_sweep", "sweep_count", "sweep_jobs", "sweep_failures",
           "sweep_progress", "waiting"]


def waiting(session: Session, key_id: int) -> int:
    """Designs this key has waiting: its queued and running jobs and its sweeps' unexpanded points."""
    jobs = session.scalar(select(func.count()).select_from(Job).where(
        Job.key_id == key_id, Job.status.in_([JobStatus.QUEUED, JobStatus.RUNNING]))) or 0
    points = session.scalar(select(func.coalesce(func.sum(Sweep.n - Sweep.expanded), 0)).where(
        Sweep.key_id == key_id, Sweep.expanded < Sweep.n, Sweep.cancelled_at.is_(None))) or 0
    return int(jobs) + int(points)


def check_quota(session: Session, key_id: int | None, adding: int, limit: int) -> None:
    """QuotaExceeded when ``adding`` more designs would put the key past ``limit`` waiting. The key's row is locked
    first (PostgreSQL; SQLite's write lock is already held): concurrent requests of one key are counted one
    after the other, so they cannot all pass the check together. Call it inside the write transaction that
    queues the work."""
    if key_id is None:
        return
    session.execute(select(ApiKey.id).where(ApiKey.id == key_id).with_for_update())
    have = waiting(session, key_id)
    if have + adding > limit:
        raise QuotaExceeded([("quota", f"this key has {have} designs waiting; {adding} more would pass the limit "
                                       f"of {limit} (KNITSHELL_MAX_WAITING_PER_KEY): wait for them to finish")])


def submit_design(session: Session, design: Design, key_id: int | None = None,
                  gradients: list[str] | None = None) -> Job:
    """Queue a design (with the gradients of its metrics with respect to ``gradients``: checked here, CatalogError
    naming the entry that is no continuous parameter of the design)."""
    params = design.model_dump(mode="json")
    if gradients:
        errors = gradient_errors(params, gradients)
        if errors:
            raise CatalogError(errors)
    return enqueue(session, params, key_id=key_id, gradients=gradients)


SWEEP_CHUNK = 250
"""Points validated outside any transaction, then queued in one short write transaction each."""


def submit_sweep(session: Session, base: Design, vary: dict[str, list[float]], method: str, n: int,
                 seed: int, max_points: int, key_id: int | None = None) -> Sweep:
    """Store a sweep's request (checked, not expanded: a request returns at once whatever its size).
    Its points are queued in chunks by :func:`expand_sweeps` (the API its first chunk after answering,
    workers the rest between their batches while its owner has few designs queued, the CLI all), each
    chunk its own short transaction; the sampling is seeded, so every expander draws the same points
    and a half-expanded sweep resumes where it stopped."""
    errors = sweep_errors(vary, n, max_points)
    if errors:
        raise CatalogError(errors)
    sweep = Sweep(spec={"base": base.model_dump(mode="json"), "vary": vary, "method": method, "n": n, "seed": seed},
                  n=n, expanded=0, key_id=key_id)
    session.add(sweep)
    session.flush()
    return sweep


def _points(spec: dict[str, Any]) -> list[dict[str, Any]]:
    vary = spec["vary"]
    return sample({k: (float(v[0]), float(v[1])) for k, v in vary.items()}, method=spec["method"],
                  n=int(spec["n"]), seed=int(spec["seed"]), integer=INTEGER_FIELDS)


def _validated(base: dict[str, Any], points: list[dict[str, Any]]) -> list[tuple[dict[str, Any], str | None]]:
    """Each point's params, and why it is not a consistent design (None when it is)."""
    out: list[tuple[dict[str, Any], str | None]] = []
    for point in points:
        params = {**base, **point}
        try:
            out.append((Design.model_validate(params).model_dump(mode="json"), None))
        except ValidationError as exc:
            reason = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'design'}: {e['msg']}" for e in exc.errors())
            out.append((params, f"invalid design: {reason}"))
    return out


EXPAND_BACKLOG = 2 * SWEEP_CHUNK
"""A worker queues a sweep's next chunk only while its owner has fewer designs queued than this: the rest of a big
sweep waits as a count (the quota counts it), not as rows, and owners' sweeps are expanded in turn."""


def expand_sweeps(engine: Engine, *, chunks: int | None = None, sweep_id: int | None = None,
                  backlog: int | None = None) -> int:
    """Queue the next chunks of sweeps not yet expanded (at most ``chunks``, or all); the number
    of points queued. The sweep of the owner with the fewest designs queued goes first, then the oldest;
    with ``backlog``, only sweeps whose owner has fewer than that queued. Two expanders never queue a
    chunk twice: the chunk's transaction moves the sweep's ``expanded`` count from the value it was
    drawn at, or writes nothing."""
    queued = 0
    done_chunks = 0
    owners_queued = (select(func.count()).select_from(Job).where(
        Job.status == JobStatus.QUEUED, func.coalesce(Job.key_id, 0) == func.coalesce(Sweep.key_id, 0))
        .correlate(Sweep).scalar_subquery())
    while chunks is None or done_chunks < chunks:
        with Session(engine) as s:
            q = select(Sweep.id, Sweep.expanded, Sweep.n, Sweep.key_id).where(Sweep.expanded < Sweep.n,
                                                                             Sweep.cancelled_at.is_(None))
            if sweep_id is not None:
                q = q.where(Sweep.id == sweep_id)
            if backlog is not None:
                q = q.where(owners_queued < backlog)
            row = s.execute(q.order_by(owners_queued, Sweep.id).limit(1)).first()
            if row is None:
                return queued
            ident, start, n, key_id = int(row[0]), int(row[1]), int(row[2]), row[3]
            spec = s.scalar(select(Sweep.spec).where(Sweep.id == ident))
        assert spec is not None
        stop = min(n, start + SWEEP_CHUNK)
        points = _validated(spec["base"], _points(spec)[start:stop])
        with Session(engine) as s, s.begin():
            s.connection(execution_options={"immediate": True})
            moved = s.execute(update(Sweep).where(Sweep.id == ident, Sweep.expanded == start,
                                                  Sweep.cancelled_at.is_(None))
                              .values(expanded=start + len(points)).returning(Sweep.id)).first()
            if moved is None:
                continue  # another expander took this chunk: draw again
            for params, error in points:
                if error is None:
                    enqueue(s, params, sweep_id=ident, key_id=key_id)
                else:
                    enqueue_invalid(s, params, error, sweep_id=ident, key_id=key_id)
        queued += len(points)
        done_chunks += 1
    return queued


def iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def job_status(session: Session, job_id: int) -> dict[str, Any] | None:
    job = session.get(Job, job_id)
    if job is None:
        return None
    result_id = session.scalar(select(Result.id).where(Result.design_id == job.design_id,
                                                       Result.solver_version == SOLVER_VERSION))
    gradients = None
    if job.gradients and job.status == JobStatus.DONE:
        gradients = session.scalar(select(Gradient.payload).where(
            Gradient.design_id == job.design_id, Gradient.solver_version == SOLVER_VERSION,
            Gradient.parameters == gradient_key(list(job.gradients))))
    return {"id": job.id, "status": job.status, "design_id": job.design_id, "sweep_id": job.sweep_id,
            "attempts": job.attempts, "error": job.error, "created_at": iso(job.created_at),
            "started_at": iso(job.started_at), "finished_at": iso(job.finished_at),
            "result": f"/api/v1/shells/{result_id}" if result_id is not None and job.status == JobStatus.DONE else None,
            "gradients_of": job.gradients, "gradients": gradients}


def sweep_jobs(session: Session, sweep_id: int, status: str | None, after: int, limit: int) -> dict[str, Any] | None:
    """A page of a sweep's jobs in id order (those of ``status`` when given) after the job id ``after``, with
    their reasons, and the cursor of the next page; None when there is no such sweep."""
    if session.get(Sweep, sweep_id) is None:
        return None
    q = select(Job).where(Job.sweep_id == sweep_id, Job.id > after)
    if status is not None:
        q = q.where(Job.status == status)
    jobs = list(session.scalars(q.order_by(Job.id).limit(limit + 1)))
    more = len(jobs) > limit
    items = [job_status(session, j.id) for j in jobs[:limit]]
    return {"items": items, "next_after": jobs[limit - 1].id if more else None}


def sweep_progress(session: Session, sweep_id: int) -> dict[str, Any] | None:
    sweep = session.get(Sweep, sweep_id)
    if sweep is None:
        return None
    counts = dict(session.execute(select(Job.status, func.count()).where(Job.sweep_id == sweep_id)
                                  .group_by(Job.status)).all())
    verdicts = dict(session.execute(
        select(Result.verdict, func.count()).select_from(Job)
        .join(Result, and_(Result.design_id == Job.design_id, Result.solver_version == SOLVER_VERSION))
        .where(Job.sweep_id == sweep_id, Job.status == JobStatus.DONE).group_by(Result.verdict)).all())
    done = counts.get(JobStatus.DONE, 0)
    failed = counts.get(JobStatus.FAILED, 0)
    created = sweep.created_at if sweep.created_at.tzinfo else sweep.created_at.replace(tzinfo=UTC)
    last = session.scalar(select(func.max(Job.finished_at)).where(Job.sweep_id == sweep_id))
    if last is not None and last.tzinfo is None:
        last = last.replace(tzinfo=UTC)
    elapsed = max(((last or datetime.now(UTC)) - created).total_seconds(), 1e-3)
    rate = done / elapsed if done else 0.0  # computed designs; invalid points fail at once
    left = sweep.n - done - failed
    if sweep.cancelled_at is not None:
        left = 0  # nothing more is coming
    return {"id": sweep.id, "n": sweep.n, "expanded": sweep.expanded, "queued": counts.get(JobStatus.QUEUED, 0),
            "cancelled": counts.get(JobStatus.CANCELLED, 0), "cancelled_at": iso(sweep.cancelled_at),
            "running": counts.get(JobStatus.RUNNING, 0), "done": done, "failed": failed,
            "feasible": int(verdicts.get("feasible", 0)), "form_only": int(verdicts.get("form only", 0)),
            "infeasible": int(verdicts.get("infeasible", 0)), "rate_per_s": rate,
            "eta_s": 0.0 if not left else (left / rate if rate > 0 else None)}


def cancel_sweep(session: Session, sweep_id: int, key_id: int | None = None, scope: str = "admin") -> bool:
    """Cancel a sweep: no more of its points are queued, its queued jobs are cancelled (running ones finish);
    False when there is none. NotOwner unless ``key_id`` owns it or is an admin key."""
    sweep = session.get(Sweep, sweep_id)
    if sweep is None:
        return False
    check_owner("sweep", sweep_id, sweep.key_id, key_id, scope)
    if sweep.cancelled_at is None:
        now = datetime.now(UTC)
        sweep.cancelled_at = now
        session.execute(update(Job).where(Job.sweep_id == sweep_id, Job.status == JobStatus.QUEUED)
                        .values(status=JobStatus.CANCELLED, finished_at=now))
    return True


def retry_job(session: Session, job_id: int, key_id: int | None = None, scope: str = "admin",
              limit: int | None = None) -> Job | None:
    """Queue a failed or cancelled job again, its attempts from zero (a job lost to dying workers, a timeout
    since raised); None for an unknown job. NotOwner unless ``key_id`` owns it or is an admin key; it counts
    against the owner's quota (``limit``) like a new job."""
    job = session.get(Job, job_id)
    if job is None:
        return None
    check_owner("job", job_id, job.key_id, key_id, scope, "retry")
    if job.status in (JobStatus.FAILED, JobStatus.CANCELLED):
        if limit is not None:
            check_quota(session, job.key_id, 1, limit)
        job.status, job.attempts, job.error, job.finished_at = JobStatus.QUEUED, 0, None, None
        job.lease_owner = job.lease_expires = None
    return job


def sweep_failures(session: Session, sweep_id: int, top: int = 5) -> list[dict[str, Any]]:
    """The most common reasons a sweep's designs failed (invalid parameters, a crash), with their counts."""
    rows = session.execute(select(Job.error, func.count()).where(Job.sweep_id == sweep_id,
                                                                 Job.status == JobStatus.FAILED)
                           .group_by(Job.error).order_by(func.count().desc(), Job.error).limit(top)).all()
    return [{"reason": (error or "no reason recorded")[:300], "count": int(n)} for error, n in rows]


def sweep_count(session: Session) -> int:
    """How many sweeps the catalog holds."""
    return int(session.scalar(select(func.count()).select_from(Sweep)) or 0)
