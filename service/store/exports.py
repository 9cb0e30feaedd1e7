"""Knit exports as queued work with a cached file: request, poll, claim under a lease, report
progress, complete, fail, download.

An export is one row per (shell, options, solver version): ``cache_key``. Asking again for the
same export returns that row, whatever its state, so a crowd asking for one shell's bundle costs
one computation; once done its file is served from the row. Workers claim exports before design
jobs (a person is waiting), at most ``max_concurrent_exports`` running across the service: on
PostgreSQL the claim takes a transaction-scoped advisory lock so two hosts cannot both take the
last slot; on SQLite ``BEGIN IMMEDIATE`` serializes claims anyway. A running export that no client
has asked about (request or status poll) for ``export_abandon_seconds`` is cancelled by its
worker; one whose worker died is claimed again (``max_attempts`` in all).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Engine, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, undefer

from core.versions import SOLVER_VERSION
from service.store.models import Design, Export, ExportStatus, Result

__all__ = ["ExportOptions", "cache_key", "claim_export", "complete_export", "design_of_shell", "export_view",
           "fail_export", "find_export", "get_export", "read_export_file", "renew_export", "request_export",
           "store_export"]

EXPORT_LOCK = 7_201_515
"""The PostgreSQL advisory lock key that serializes export claims (the concurrency cap)."""


@dataclass(frozen=True)
class ExportOptions:
    """What a client asked for (checked by the API): a format, one section or all, the knitout
    check (auto, true, false), DAT files in the bundle, and the membrane resolution the form is
    re-evaluated at (a sweep runs coarse; the chosen shell is exported fine)."""

    format: str = "zip"
    section: str | None = None
    validate: str = "auto"
    dat: bool = False
    membrane_resolution: float | None = None
    """Re-evaluate the shell's form at this resolution level first (m); None: the shell's own level."""

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"format": self.format, "section": self.section, "validate": self.validate,
                               "dat": self.dat}
        if self.membrane_resolution is not None:  # absent otherwise: earlier exports keep their keys
            out["membrane_resolution"] = self.membrane_resolution
        return out

    def design(self, params: dict[str, Any]) -> dict[str, Any]:
        """The design parameters the export evaluates: the shell's, at the asked level."""
        if self.membrane_resolution is None:
            return params
        return {**params, "membrane_resolution": self.membrane_resolution}


def cache_key(shell_id: int, options: ExportOptions) -> str:
    payload = {"shell": shell_id, "solver_version": SOLVER_VERSION, **options.as_dict()}
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()


def find_export(session: Session, shell_id: int, options: ExportOptions) -> Export | None:
    return session.scalar(select(Export).where(Export.cache_key == cache_key(shell_id, options)))


def request_export(session: Session, shell_id: int, options: ExportOptions, key_id: int | None = None) -> Export:
    """The export of these options: the cached one (done or failed: the same shell, options and
    solver give the same outcome), the one queued or running (now wanted again), or a new queued
    one. A cancelled one is queued again. The caller commits (its session should hold SQLite's
    write lock from its start: see ``_writing``)."""
    _writing(session)
    now = time.time()
    row = find_export(session, shell_id, options)
    if row is None:
        row = Export(cache_key=cache_key(shell_id, options), shell_id=shell_id, solver_version=SOLVER_VERSION,
                     options=options.as_dict(), status=ExportStatus.QUEUED, progress=0.0, attempts=0,
                     wanted_at=now, key_id=key_id, stage="queued: waiting for a worker")
        try:
            with session.begin_nested():
                session.add(row)
                session.flush()
        except IntegrityError:  # another request queued it first
            found = find_export(session, shell_id, options)
            assert found is not None
            row = found
    if row.status == ExportStatus.CANCELLED:
        row.status, row.progress, row.attempts, row.error = ExportStatus.QUEUED, 0.0, 0, None
        row.stage, row.started_at, row.finished_at = "queued again: waiting for a worker", None, None
        row.lease_owner = row.lease_expires = None
    row.wanted_at = now
    session.flush()
    return row


def _writing(session: Session) -> None:
    """Begin the session's transaction with SQLite's write lock (BEGIN IMMEDIATE) unless it has
    begun: a deferred transaction that read first cannot take the lock later when another writer
    committed meanwhile (SQLITE_BUSY at once)."""
    if not session.in_transaction():
        session.connection(execution_options={"immediate": True})


def get_export(session: Session, export_id: int, *, touch: bool = False) -> Export | None:
    """The export row; ``touch`` records that a client still waits for it (a status poll)."""
    if touch:
        _writing(session)
        session.execute(update(Export).where(Export.id == export_id,
                                             Export.status.in_([ExportStatus.QUEUED, ExportStatus.RUNNING]))
                        .values(wanted_at=time.time()))
    return session.get(Export, export_id)


def export_view(row: Export) -> dict[str, Any]:
    """The API's picture of an export: its state, progress, what it is doing, and where its file is."""
    done = row.status == ExportStatus.DONE
    return {"id": row.id, "shell_id": row.shell_id, "solver_version": row.solver_version, "options": row.options,
            "status": row.status, "progress": 1.0 if done else round(row.progress, 4), "stage": row.stage,
            "error": row.error, "attempts": row.attempts, "check": row.check, "size": row.size,
            "filename": row.filename, "created_at": _iso(row.created_at), "started_at": _iso(row.started_at),
            "finished_at": _iso(row.finished_at),
            "download": f"/api/v1/exports/{row.id}/download" if done else None}


def _iso(value: datetime | None) -> str | None:
    return None if value is None else value.isoformat()


def read_export_file(session: Session, export_id: int) -> tuple[Export, bytes] | None:
    """A done export's row and file, or None."""
    row = session.scalar(select(Export).options(undefer(Export.content)).where(
        Export.id == export_id, Export.status == ExportStatus.DONE))
    if row is None or row.content is None:
        return None
    return row, row.content


def store_export(session: Session, shell_id: int, options: ExportOptions, filename: str, media_type: str,
                 content: bytes, check: str) -> None:
    """Cache a file computed in the request (the dashboard's one-section stitch map). The caller commits."""
    row = request_export(session, shell_id, options)
    if row.status == ExportStatus.DONE:
        return
    now = datetime.now(UTC)
    row.status, row.progress, row.stage, row.error = ExportStatus.DONE, 1.0, "done", None
    row.filename, row.media_type, row.content, row.size, row.check = filename, media_type, content, len(content), check
    row.started_at, row.finished_at = row.started_at or now, now


def design_of_shell(bind: Engine | Session, shell_id: int) -> dict[str, Any] | None:
    """The design parameters of a stored shell (a results row), in one small query (not the
    shell's metrics and form)."""
    query = select(Design.params).join(Result, Result.design_id == Design.id).where(Result.id == shell_id)
    if isinstance(bind, Session):
        params = bind.scalar(query)
    else:
        with Session(bind) as session:
            params = session.scalar(query)
    return None if params is None else dict(params)


def unknittable(session: Session, shell_id: int) -> list[str] | None:
    """Why a stored shell cannot be knitted, when its row already says so (``fabricable`` false): the reasons of
    its design's fabrication checks (no form-finding: milliseconds); None when it can, or is not known not to."""
    from core.shell.design import Design as DesignModel
    from core.shell.fabrication import fabrication
    from core.shell.pattern import strut_pattern

    row = session.execute(select(Result.fabricable, Design.params).join(Design, Design.id == Result.design_id)
                          .where(Result.id == shell_id)).first()
    if row is None or row[0] is not False:
        return None
    try:
        design = DesignModel.model_validate(row[1])
    except ValueError:
        return ["its fabrication checks failed"]
    return list(fabrication(strut_pattern(design), design).reasons) or ["its fabrication checks failed"]


_STALE = ("(status = 'running' AND (lease_expires < :now OR lease_owner IN "
          "(SELECT owner FROM workers WHERE last_seen < :dead)))")
_CLAIM = f"""
UPDATE exports SET status = 'running', lease_owner = :owner, lease_expires = :expires,
       attempts = attempts + 1, started_at = :now_dt, stage = 'claimed by a worker'
WHERE id = (
    SELECT id FROM exports WHERE (status = 'queued' OR {_STALE})
    ORDER BY id LIMIT 1 {{lock}}
)
AND (SELECT count(*) FROM exports WHERE status = 'running' AND NOT {_STALE}) < :cap
RETURNING id, shell_id, options
"""


def claim_export(engine: Engine, owner: str, *, lease_seconds: float, dead_after_seconds: float, cap: int,
                 abandon_seconds: float, max_attempts: int) -> tuple[int, int, ExportOptions] | None:
    """Claim the oldest waiting export for ``owner`` when fewer than ``cap`` run: a queued one, or a
    running one whose worker stopped. First, in the same transaction, exports nobody asked about for
    ``abandon_seconds`` are cancelled and those whose worker died ``max_attempts`` times failed.
    Returns (export id, shell id, options) or None."""
    with engine.connect() as conn:  # a read first: an idle worker takes no write lock when none waits
        waiting = conn.execute(text("SELECT 1 FROM exports WHERE status IN ('queued', 'running') LIMIT 1")).first()
    if waiting is None:
        return None
    now = time.time()
    postgres = engine.dialect.name == "postgresql"
    p = {"now": now, "dead": now - dead_after_seconds, "now_dt": datetime.now(UTC)}
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        if postgres:
            conn.execute(text("SELECT pg_advisory_xact_lock(:k)"), {"k": EXPORT_LOCK})
        conn.execute(text(f"UPDATE exports SET status = 'cancelled', lease_owner = NULL, lease_expires = NULL, "
                          f"finished_at = :now_dt, stage = :why WHERE wanted_at < :wanted "
                          f"AND (status = 'queued' OR {_STALE})"),
                     {**p, "wanted": now - abandon_seconds,
                      "why": f"cancelled: no client asked about it for {abandon_seconds:g} s"})
        conn.execute(text(f"UPDATE exports SET status = 'failed', lease_owner = NULL, lease_expires = NULL, "
                          f"finished_at = :now_dt, error = :why WHERE attempts >= :max AND {_STALE}"),
                     {**p, "max": max_attempts,
                      "why": f"the worker running it stopped during each of its {max_attempts} attempts"})
        row = conn.execute(text(_CLAIM.format(lock="FOR UPDATE SKIP LOCKED" if postgres else "")),
                           {**p, "owner": owner, "expires": now + lease_seconds, "cap": cap}).first()
    if row is None:
        return None
    options = row[2] if isinstance(row[2], dict) else json.loads(row[2])
    return int(row[0]), int(row[1]), ExportOptions(**options)


def renew_export(engine: Engine, owner: str, export_id: int, lease_seconds: float, *,
                 progress: float | None = None, stage: str | None = None) -> float | None:
    """Extend the lease (and record progress); returns when a client last asked for the export,
    or None when this worker no longer holds it."""
    values: dict[str, Any] = {"lease_expires": time.time() + lease_seconds}
    if progress is not None:
        values["progress"] = max(0.0, min(1.0, progress))
    if stage is not None:
        values["stage"] = stage[:500]
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        row = conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner,
                                                Export.status == ExportStatus.RUNNING)
                           .values(**values).returning(Export.wanted_at)).first()
    return None if row is None else float(row[0])


def complete_export(engine: Engine, owner: str, export_id: int, *, filename: str, media_type: str, content: bytes,
                    check: str) -> bool:
    """Store the file and mark the export done; False when the lease was lost."""
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        row = conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner,
                                                Export.status == ExportStatus.RUNNING)
                           .values(status=ExportStatus.DONE, progress=1.0, stage="done", error=None,
                                   filename=filename, media_type=media_type, content=content, size=len(content),
                                   check=check, finished_at=datetime.now(UTC), lease_owner=None,
                                   lease_expires=None).returning(Export.id)).first()
    return row is not None


def fail_export(engine: Engine, owner: str, export_id: int, error: str, *,
                status: ExportStatus = ExportStatus.FAILED) -> None:
    """End the export as failed (with the reason) or cancelled."""
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner)
                     .values(status=status, error=error[:4000], stage=status.value, lease_owner=None,
                             lease_expires=None, finished_at=datetime.now(UTC)))
