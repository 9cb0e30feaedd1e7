"""Every database operation of the job queue: enqueue, claim, heartbeat, complete, fail, release.

Claims are one statement each: on PostgreSQL ``FOR UPDATE SKIP LOCKED`` in the sub-select, so
workers on many hosts never wait on each other's rows; on SQLite inside ``BEGIN IMMEDIATE``, so
the claiming transaction holds the write lock from its start and cannot hit SQLITE_BUSY half-way.
A job whose lease expired, or whose worker stopped heartbeating into ``workers`` (killed or
lost), is claimable again; results are
written with a unique key on (design, solver version), so a re-run never writes twice.
"""

from __future__ import annotations

import hashlib
import json
import time
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Engine, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from core.versions import SOLVER_VERSION
from service.store.models import ClaimTurn, Design, Gradient, Job, JobStatus, Result, Worker, WorkerRole

__all__ = ["canonical", "design_hash", "enqueue", "enqueue_invalid", "claim", "heartbeat", "complete", "complete_many",
           "fail", "gradient_key", "gradients_wanted", "params_of", "release"]


def gradient_key(parameters: list[str]) -> str:
    """The stored key of a parameter set: the names sorted, joined by commas."""
    return ",".join(sorted(set(parameters)))


def canonical(params: dict[str, Any]) -> str:
    return json.dumps(params, sort_keys=True, separators=(",", ":"))


def design_hash(params: dict[str, Any]) -> str:
    return hashlib.sha256(canonical(params).encode()).hexdigest()


def design_row_id(session: Session, params: dict[str, Any]) -> int:
    """The design row of these params (created once, whoever writes first)."""
    h = design_hash(params)
    found = session.scalar(select(Design.id).where(Design.hash == h))
    if found is not None:
        return found
    try:
        with session.begin_nested():
            row = Design(hash=h, params=params)
            session.add(row)
            session.flush()
            return row.id
    except IntegrityError:  # another writer stored it first
        return session.scalars(select(Design.id).where(Design.hash == h)).one()


def enqueue(session: Session, params: dict[str, Any], *, sweep_id: int | None = None,
            campaign_id: int | None = None, priority: int = 0, key_id: int | None = None,
            gradients: list[str] | None = None) -> Job:
    """Queue one design (validated params), with the gradients of its metrics with respect to ``gradients`` when
    given. A design already in the catalog at this solver version (and those gradients) completes at once from
    the stored result."""
    design_id = design_row_id(session, params)
    done = session.scalar(select(Result.id).where(Result.design_id == design_id,
                                                 Result.solver_version == SOLVER_VERSION))
    if done is not None and gradients:
        done = session.scalar(select(Gradient.id).where(Gradient.design_id == design_id,
                                                        Gradient.solver_version == SOLVER_VERSION,
                                                        Gradient.parameters == gradient_key(gradients)))
    now = datetime.now(UTC)
    job = Job(design_id=design_id, sweep_id=sweep_id, campaign_id=campaign_id, priority=priority, key_id=key_id,
              status=JobStatus.DONE if done is not None else JobStatus.QUEUED, attempts=0,
              finished_at=now if done is not None else None, gradients=sorted(set(gradients)) if gradients else None)
    session.add(job)
    session.flush()
    return job


def enqueue_invalid(session: Session, params: dict[str, Any], error: str, *, sweep_id: int | None = None,
                    key_id: int | None = None) -> Job:
    """Record a point that is not a valid design as a failed job with the reason (never claimed)."""
    now = datetime.now(UTC)
    job = Job(design_id=design_row_id(session, params), sweep_id=sweep_id, key_id=key_id, status=JobStatus.FAILED,
              attempts=0,
              priority=0, error=error[:4000], finished_at=now)
    session.add(job)
    session.flush()
    return job


_STALE = ("status = 'running' AND (lease_expires < :now OR lease_owner IN (SELECT owner FROM workers "
          "WHERE last_seen < :dead))")
_FIRST_STALE = f"SELECT MIN(id) FROM jobs WHERE {_STALE} GROUP BY lease_owner"
_RECLAIM = (
    # the first unfinished job of each dead worker's batch (a batch is worked in id order) is the one it was
    # computing when it died; the rest never started (or were computed but not yet stored): their attempt is
    # given back
    text(f"UPDATE jobs SET attempts = attempts - 1 WHERE {_STALE} AND attempts > 0 AND id NOT IN ({_FIRST_STALE})"),
    # the first keeps the attempt, and fails once it has killed max_attempts workers
    text(f"UPDATE jobs SET status = 'failed', finished_at = :now_dt, lease_owner = NULL, lease_expires = NULL, "
         f"error = :why WHERE {_STALE} AND attempts >= :max AND id IN ({_FIRST_STALE})"),
)
_REQUEUE = text(f"UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires = NULL WHERE {_STALE}")
_OWNERS = text("SELECT DISTINCT COALESCE(key_id, 0) FROM jobs WHERE status = 'queued'")
_OWNER_JOBS = ("SELECT id FROM jobs WHERE status = 'queued' AND {owner} ORDER BY priority DESC, id "
               "LIMIT :n {lock}")
DIED = ("its worker died while computing it, as many times as max_attempts allows (the process was killed: a "
        "crash in compiled code, the out-of-memory killer, or a signal); the design is not retried")


def claim(engine: Engine, owner: str, n: int, lease_seconds: float,
          dead_after_seconds: float | None = None, max_attempts: int | None = None) -> list[tuple[int, int]]:
    """Claim up to ``n`` jobs for ``owner``, fairly across the keys that queued them: the owners with waiting work
    take turns (round-robin, the owner served longest ago first, ``claim_turns``), and within an owner its
    higher priorities first (a campaign's evaluations before its sweeps), then the oldest. Queued jobs are
    claimable, and running ones whose lease expired or whose worker has not been seen for
    ``dead_after_seconds`` (it was killed: its jobs need not wait for the lease). With ``max_attempts``,
    each dead batch's first unfinished job is charged the attempt and failed (:data:`DIED`) once it has had
    ``max_attempts`` (a design that kills its worker is not retried forever), the rest not charged.
    Returns (job id, design id) pairs, in id order (the order a worker works them)."""
    now = time.time()
    dead = now - (dead_after_seconds if dead_after_seconds is not None else lease_seconds)
    postgres = engine.dialect.name == "postgresql"
    lock = "FOR UPDATE SKIP LOCKED" if postgres else ""
    params = {"owner": owner, "expires": now + lease_seconds, "now": now, "n": n, "dead": dead,
              "now_dt": datetime.now(UTC)}
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        if max_attempts is not None:
            for statement in _RECLAIM:
                conn.execute(statement, {**params, "max": max_attempts, "why": DIED})
        conn.execute(_REQUEUE, params)
        owners: list[int] = list(map(int, conn.execute(_OWNERS).scalars().all()))
        if not owners:
            return []
        turns = {int(k): float(t) for k, t in conn.execute(select(ClaimTurn.key_id, ClaimTurn.last_claim)
                                                           .where(ClaimTurn.key_id.in_(owners))).all()}
        owners.sort(key=lambda k: (turns.get(k, 0.0), k))
        queues: list[list[int]] = []
        for k in owners:
            who = "key_id IS NULL" if k == 0 else "key_id = :k"
            found = conn.execute(text(_OWNER_JOBS.format(owner=who, lock=lock)), {"k": k, "n": n})
            queues.append(list(map(int, found.scalars().all())))
        chosen = [q[rank] for rank in range(n) for q in queues if rank < len(q)][:n]
        served = [k for k, q in zip(owners, queues, strict=True) if q and q[0] in chosen]
        rows = conn.execute(
            update(Job).where(Job.id.in_(chosen), Job.status == JobStatus.QUEUED)
            .values(status=JobStatus.RUNNING, lease_owner=owner, lease_expires=params["expires"],
                    attempts=Job.attempts + 1, started_at=params["now_dt"])
            .returning(Job.id, Job.design_id)).all()
        _served(conn, served, now)
    return sorted((int(r[0]), int(r[1])) for r in rows)


def _served(conn: Any, owners: list[int], now: float) -> None:
    """Record that these owners were just served (their turn goes to the back)."""
    if not owners:
        return
    if conn.dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as upsert
    else:
        from sqlalchemy.dialects.sqlite import insert as upsert  # type: ignore[assignment]
    statement = upsert(ClaimTurn).values([{"key_id": k, "last_claim": now} for k in owners])
    conn.execute(statement.on_conflict_do_update(index_elements=["key_id"], set_={"last_claim": now}))


def heartbeat(engine: Engine, owner: str, job_ids: list[int], lease_seconds: float) -> None:
    if not job_ids:
        return
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        conn.execute(
            text("UPDATE jobs SET lease_expires = :e WHERE lease_owner = :o AND status = 'running' "
                 "AND id IN (" + ",".join(str(int(i)) for i in job_ids) + ")"),
            {"e": time.time() + lease_seconds, "o": owner},
        )


def _insert_once(engine: Engine, table: Any) -> Any:
    """INSERT that leaves an existing row alone (the unique key decides), in the engine's dialect."""
    if engine.dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as pg_insert

        return pg_insert(table).on_conflict_do_nothing()
    from sqlalchemy.dialects.sqlite import insert as sqlite_insert

    return sqlite_insert(table).on_conflict_do_nothing()


def complete(engine: Engine, owner: str, job_id: int, design_id: int, row: dict[str, Any]) -> bool:
    """Store the result (once per design and solver version) and mark the job done, in one
    transaction of two statements. False when the lease was lost (another worker owns the job now)."""
    return bool(complete_many(engine, owner, [(job_id, design_id, row)]))


def complete_many(engine: Engine, owner: str, done: list[tuple[int, int, dict[str, Any]]]) -> list[int]:
    """Store several results and mark their jobs done in one transaction of two statements (an
    UPDATE of the jobs still leased to ``owner``, one multi-row INSERT of their results); returns
    the ids stored. Jobs whose lease was lost are left to their new owner."""
    if not done:
        return []
    now = datetime.now(UTC)
    ids = [int(j) for j, _, _ in done]
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        mine = {int(i) for i in conn.execute(
            update(Job).where(Job.id.in_(ids), Job.lease_owner == owner, Job.status == JobStatus.RUNNING)
            .values(status=JobStatus.DONE, finished_at=now, lease_owner=None, lease_expires=None)
            .returning(Job.id)).scalars()}
        kept = [(d, dict(row)) for j, d, row in done if int(j) in mine]
        found = [(d, row.pop("gradients")) for d, row in kept if row.get("gradients") is not None]
        rows = [{"design_id": d, "created_at": now, **row} for d, row in kept]
        if rows:
            conn.execute(_insert_once(engine, Result.__table__), rows)
        if found:  # the gradients a job asked for, once per design, version and parameter set
            conn.execute(_insert_once(engine, Gradient.__table__), [
                {"design_id": d, "solver_version": SOLVER_VERSION, "created_at": now,
                 "parameters": gradient_key(list(g["parameters"])), "payload": g} for d, g in found])
    return [j for j in ids if j in mine]


def gradients_wanted(engine: Engine, job_ids: list[int]) -> dict[int, list[str]]:
    """The parameters each job of a claimed batch wants the gradients for (jobs that want none are left out)."""
    if not job_ids:
        return {}
    with Session(engine) as session:
        rows = session.execute(select(Job.id, Job.gradients).where(Job.id.in_(job_ids),
                                                                   Job.gradients.is_not(None))).tuples().all()
    return {int(i): list(g) for i, g in rows if g}


def params_of(engine: Engine, design_ids: list[int]) -> dict[int, dict[str, Any]]:
    """Design parameters by design id, for a claimed batch in one query."""
    if not design_ids:
        return {}
    with Session(engine) as session:
        rows = session.execute(select(Design.id, Design.params).where(Design.id.in_(design_ids))).tuples().all()
    return {int(i): dict(p) for i, p in rows}


def fail(engine: Engine, owner: str, job_id: int, error: str, max_attempts: int) -> None:
    with Session(engine) as session, session.begin():
        session.connection(execution_options={"immediate": True})
        job = session.get(Job, job_id)
        if job is None or job.lease_owner != owner:
            return
        job.error = error[:4000]
        job.lease_owner = None
        job.lease_expires = None
        if job.attempts >= max_attempts:
            job.status = JobStatus.FAILED
            job.finished_at = datetime.now(UTC)
        else:
            job.status = JobStatus.QUEUED


def release(engine: Engine, owner: str, job_ids: list[int]) -> None:
    """Give claimed jobs back to the queue (a worker stopping), without counting the attempt."""
    if not job_ids:
        return
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        conn.execute(
            text("UPDATE jobs SET status = 'queued', lease_owner = NULL, lease_expires = NULL, "
                 "attempts = attempts - 1 WHERE lease_owner = :o AND status = 'running' AND id IN ("
                 + ",".join(str(int(i)) for i in job_ids) + ")"),
            {"o": owner},
        )


def seen(engine: Engine, owner: str, role: WorkerRole = WorkerRole.WORKER) -> None:
    """Record that this worker (or driver) is alive, for ``/health``."""

    with Session(engine) as session, session.begin():
        session.connection(execution_options={"immediate": True})
        row = session.get(Worker, owner)
        if row is None:
            session.add(Worker(owner=owner, role=role, last_seen=time.time()))
        else:
            row.last_seen = time.time()
