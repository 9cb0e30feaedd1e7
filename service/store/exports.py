"""Knit exports as queued work with a cached file: request, poll, claim under a lease, report
progress, complete, fail, download.

An export is one row per (shell, canonical options, solver version): ``cache_key``. Options are
canonicalized first (:meth:`ExportOptions.canonical`), and asking again for the same export returns
that row, whatever its state, so a crowd asking for one shell's bundle costs one computation; once
done its file is streamed from the row (:func:`export_chunks`). The files cached are bounded in
bytes (``export_cache_bytes``), the least recently used evicted first, and each key may have
``max_exports_per_key`` queued or running.

A worker checks for an export between its design batches (a person is waiting), at most
``max_concurrent_exports`` running across the service and, while design jobs wait, at most
``export_share`` of the live workers: on PostgreSQL the claim takes a transaction-scoped advisory
lock so two hosts cannot both take the last slot; on SQLite ``BEGIN IMMEDIATE`` serializes claims
anyway. A running export that no client has asked about (request or status poll) for
``export_abandon_seconds`` is cancelled by its worker; one whose worker died is claimed again
(``max_attempts`` in all, then failed: "worker lost"; an admin may retry it).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Engine, delete, func, select, text, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from core.versions import SOLVER_VERSION
from service.store.models import ApiKey, Design, Export, ExportStatus, Result
from service.store.requests import QuotaExceeded

__all__ = ["ExportGone", "ExportLimit", "ExportOptions", "active_exports", "cache_key", "claim_export",
           "complete_export", "design_of_shell", "evict", "export_chunks", "export_view", "fail_export", "find_export",
           "get_export", "open_export", "release_export", "renew_export", "request_export",
           "retry_export",
           "store_export", "store_failure"]

UNFORMED = frozenset({"knitout", "stitchmap", "dat"})
"""Formats made from the flat pattern alone: the form's resolution does not change them."""
SECTIONLESS = frozenset({"assembly", "obj", "glb", "3dm", "compas", "speckle"})
"""Formats of the whole shell: a section does not change them."""
CHECKED = frozenset({"zip", "knitout", "dat"})
"""Formats whose knitout the interpreter may check."""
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

    def canonical(self, params: dict[str, Any]) -> ExportOptions:
        """The same export named one way, so that equivalent requests share one cache row: the resolution
        snapped to the model's levels (:func:`core.shell.design.resolution_level`) and dropped when it is the
        shell's own level or the format does not use the form; no knitout check for a format without
        knitout, no section for one without sections, DAT files only in a zip."""
        from core.shell.design import resolution_level

        h = self.membrane_resolution
        if h is not None:
            h = resolution_level(h)
            own = params.get("membrane_resolution")
            if self.format in UNFORMED or (own is not None and resolution_level(float(own)) == h):
                h = None
        return ExportOptions(format=self.format,
                             section=None if self.format in SECTIONLESS else self.section,
                             validate=self.validate if self.format in CHECKED else "false",
                             dat=self.dat and self.format == "zip", membrane_resolution=h)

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


class ExportLimit(QuotaExceeded):
    """A key already has as many exports queued or running as ``max_exports_per_key`` allows (a 429)."""


def active_exports(session: Session, key_id: int | None) -> int:
    """Exports this key has queued or running."""
    owner = Export.key_id.is_(None) if key_id is None else Export.key_id == key_id
    return int(session.scalar(select(func.count()).select_from(Export).where(
        owner, Export.status.in_([ExportStatus.QUEUED, ExportStatus.RUNNING]))) or 0)


def request_export(session: Session, shell_id: int, options: ExportOptions, key_id: int | None = None,
                   max_per_key: int | None = None) -> Export:
    """The export of these options: the cached one (done or failed: the same shell, options and
    solver give the same outcome), the one queued or running (now wanted again), or a new queued
    one. A cancelled one is queued again. A new or requeued export counts against the asking key's
    ``max_per_key`` exports queued or running (ExportLimit past it; the key's row locked first on
    PostgreSQL, so concurrent requests are counted one after the other). The caller commits (its
    session should hold SQLite's write lock from its start: see ``_writing``)."""
    _writing(session)
    now = time.time()
    row = find_export(session, shell_id, options)
    if (row is None or row.status == ExportStatus.CANCELLED) and max_per_key is not None:
        _check_limit(session, key_id, max_per_key)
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
    if row.status == ExportStatus.DONE:
        row.used_at = now
    session.flush()
    return row


def _check_limit(session: Session, key_id: int | None, limit: int) -> None:
    if key_id is not None:
        session.execute(select(ApiKey.id).where(ApiKey.id == key_id).with_for_update())
    have = active_exports(session, key_id)
    if have >= limit:
        raise ExportLimit([("exports", f"this key has {have} exports queued or running, the most one key may have "
                                       f"(KNITSHELL_MAX_EXPORTS_PER_KEY {limit}): wait for one to finish")])


def _writing(session: Session) -> None:
    """Begin the session's transaction with SQLite's write lock (BEGIN IMMEDIATE) unless it has
    begun: a deferred transaction that read first cannot take the lock later when another writer
    committed meanwhile (SQLITE_BUSY at once)."""
    if not session.in_transaction():
        session.connection(execution_options={"immediate": True})


TOUCH_SECONDS = 2.0
"""A poll records that a client still waits at most this often (a write: a crowd of polls is mostly reads)."""


def get_export(session: Session, export_id: int, *, touch: bool = False, abandon_seconds: float = 120.0
               ) -> Export | None:
    """The export row; ``touch`` records that a client still waits for it (a status poll), a write only
    when the export is queued or running and was last recorded more than :data:`TOUCH_SECONDS` (or a
    tenth of ``abandon_seconds``, if less) ago."""
    row = session.get(Export, export_id)
    now = time.time()
    every = min(TOUCH_SECONDS, abandon_seconds / 10)
    if (touch and row is not None and row.status in (ExportStatus.QUEUED, ExportStatus.RUNNING)
            and row.wanted_at < now - every):
        session.rollback()
        _writing(session)
        session.execute(update(Export).where(Export.id == export_id,
                                             Export.status.in_([ExportStatus.QUEUED, ExportStatus.RUNNING]))
                        .values(wanted_at=now))
        session.expire_all()
        row = session.get(Export, export_id)
    return row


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


def open_export(session: Session, export_id: int) -> Export | None:
    """A done export's row (not its file), marked used now (the cache evicts the least recently used); the
    caller commits."""
    _writing(session)
    row = session.scalar(select(Export).where(Export.id == export_id, Export.status == ExportStatus.DONE))
    if row is not None:
        row.used_at = time.time()
    return row


CHUNK_BYTES = 256 * 2**10
"""A download reads the file this much at a time (one short read each, a pooled connection between them)."""


def export_chunks(engine: Engine, export_id: int, size: int, chunk: int = CHUNK_BYTES) -> Iterator[bytes]:
    """A done export's file in pieces, never whole in memory: SQLite's incremental blob reads, PostgreSQL's
    ``substring`` of the bytea. Each piece is its own short read (no connection held between them, so a slow
    client holds no connection); a file evicted meanwhile ends the stream early (ExportGone)."""
    sent = 0
    while sent < size:
        n = min(chunk, size - sent)
        with engine.connect() as conn:
            if engine.dialect.name == "sqlite":
                raw = conn.connection.driver_connection
                try:
                    with raw.blobopen("exports", "content", export_id, readonly=True) as blob:  # type: ignore[union-attr]
                        blob.seek(sent)
                        piece = blob.read(n)
                except Exception as exc:  # noqa: BLE001 - the row or its file is gone
                    raise ExportGone(f"export {export_id} left the cache during its download") from exc
            else:
                piece = conn.execute(text("SELECT substring(content FROM :o FOR :n) FROM exports WHERE id = :i "
                                          "AND status = 'done'"), {"o": sent + 1, "n": n, "i": export_id}).scalar()
            conn.rollback()
        if not piece:
            raise ExportGone(f"export {export_id} left the cache during its download")
        sent += len(piece)
        yield bytes(piece)


class ExportGone(RuntimeError):
    """A file evicted from the cache while it was being downloaded."""


def evict(conn: Any, cap_bytes: int, keep: int | None = None) -> int:
    """Delete the least recently used done exports until the cached files hold at most ``cap_bytes`` (``keep``,
    the file just stored, is never evicted); returns how many were deleted. They are computed again when
    asked for."""
    total = int(conn.execute(text("SELECT COALESCE(SUM(size), 0) FROM exports WHERE status = 'done'")).scalar() or 0)
    if total <= cap_bytes:
        return 0
    rows = conn.execute(text("SELECT id, size FROM exports WHERE status = 'done' AND id != :keep "
                             "ORDER BY COALESCE(used_at, 0), id"), {"keep": keep or 0}).all()
    doomed = []
    for ident, size in rows:
        if total <= cap_bytes:
            break
        doomed.append(int(ident))
        total -= int(size or 0)
    if doomed:
        conn.execute(delete(Export).where(Export.id.in_(doomed)))
    return len(doomed)


def store_export(session: Session, shell_id: int, options: ExportOptions, filename: str, media_type: str,
                 content: bytes, check: str, cap_bytes: int | None = None) -> None:
    """Cache a file computed in the request (the dashboard's one-section stitch map), then evict past
    ``cap_bytes``. The caller commits."""
    row = request_export(session, shell_id, options)
    if row.status == ExportStatus.DONE:
        return
    now = datetime.now(UTC)
    row.status, row.progress, row.stage, row.error = ExportStatus.DONE, 1.0, "done", None
    row.filename, row.media_type, row.content, row.size, row.check = filename, media_type, content, len(content), check
    row.started_at, row.finished_at, row.used_at = row.started_at or now, now, time.time()
    session.flush()
    if cap_bytes is not None:
        evict(session.connection(), cap_bytes, keep=row.id)


def store_failure(session: Session, shell_id: int, options: ExportOptions, error: str) -> None:
    """Cache a failure computed in the request (a stitch map of a shell its machine cannot knit): asked again,
    it is a 409 from the row, not the same seconds of CPU. The caller commits."""
    row = request_export(session, shell_id, options)
    if row.status in (ExportStatus.DONE, ExportStatus.FAILED):
        return
    now = datetime.now(UTC)
    row.status, row.stage, row.error = ExportStatus.FAILED, "failed", error[:4000]
    row.started_at, row.finished_at = row.started_at or now, now


def retry_export(session: Session, export_id: int) -> Export | None:
    """Queue a failed or cancelled export again from the start (its owner or an admin asks: the caller checks);
    None for an unknown export. The caller commits."""
    _writing(session)
    row = session.get(Export, export_id)
    if row is None:
        return None
    if row.status in (ExportStatus.FAILED, ExportStatus.CANCELLED):
        row.status, row.progress, row.attempts, row.error = ExportStatus.QUEUED, 0.0, 0, None
        row.stage, row.started_at, row.finished_at = "queued again: waiting for a worker", None, None
        row.lease_owner = row.lease_expires = None
        row.wanted_at = time.time()
    return row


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
    ORDER BY (SELECT count(*) FROM exports AS mine WHERE mine.status = 'running'
              AND COALESCE(mine.key_id, 0) = COALESCE(exports.key_id, 0)), id LIMIT 1 {{lock}}
)
AND (SELECT count(*) FROM exports WHERE status = 'running' AND NOT {_STALE}) < (CASE
    WHEN EXISTS (SELECT 1 FROM jobs WHERE status = 'queued') THEN :share ELSE :cap END)
RETURNING id, shell_id, options
"""


def claim_export(engine: Engine, owner: str, *, lease_seconds: float, dead_after_seconds: float, cap: int,
                 abandon_seconds: float, max_attempts: int,
                 share: float = 1.0) -> tuple[int, int, ExportOptions] | None:
    """Claim a waiting export for ``owner``: a queued one, or a running one whose worker stopped; of the key
    with the fewest exports running, the oldest. At most ``cap`` run across the service, and while design
    jobs wait at most ``share`` of the live workers (at least one): exports never take every worker from
    the design work, and get them all when it is idle. First, in the same transaction, exports nobody asked
    about for ``abandon_seconds`` are cancelled and those whose worker died ``max_attempts`` times failed.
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
                      "why": f"worker lost {max_attempts} times: the worker running it stopped during each of "
                             f"its {max_attempts} attempts (an admin may retry it)"})
        live = int(conn.execute(text("SELECT count(*) FROM workers WHERE role = 'worker' AND last_seen >= :dead"),
                                p).scalar() or 0)
        shared = min(cap, max(1, int(live * share)))
        row = conn.execute(text(_CLAIM.format(lock="FOR UPDATE SKIP LOCKED" if postgres else "")),
                           {**p, "owner": owner, "expires": now + lease_seconds, "cap": cap, "share": shared}).first()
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
                    check: str, cap_bytes: int | None = None) -> bool:
    """Store the file and mark the export done, then evict the least recently used files past ``cap_bytes``
    (:func:`evict`, in the same transaction); False when the lease was lost."""
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        row = conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner,
                                                Export.status == ExportStatus.RUNNING)
                           .values(status=ExportStatus.DONE, progress=1.0, stage="done", error=None,
                                   filename=filename, media_type=media_type, content=content, size=len(content),
                                   check=check, finished_at=datetime.now(UTC), lease_owner=None,
                                   lease_expires=None, used_at=time.time()).returning(Export.id)).first()
        if row is not None and cap_bytes is not None:
            evict(conn, cap_bytes, keep=export_id)
    return row is not None


def release_export(engine: Engine, owner: str, export_id: int) -> None:
    """Give a running export back to the queue (its worker is stopping), its attempt not counted."""
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner,
                                          Export.status == ExportStatus.RUNNING)
                     .values(status=ExportStatus.QUEUED, lease_owner=None, lease_expires=None, progress=0.0,
                             attempts=Export.attempts - 1, stage="queued again: its worker stopped"))


def fail_export(engine: Engine, owner: str, export_id: int, error: str, *,
                status: ExportStatus = ExportStatus.FAILED) -> None:
    """End the export as failed (with the reason) or cancelled."""
    with engine.connect().execution_options(immediate=True) as conn, conn.begin():
        conn.execute(update(Export).where(Export.id == export_id, Export.lease_owner == owner)
                     .values(status=status, error=error[:4000], stage=status.value, lease_owner=None,
                             lease_expires=None, finished_at=datetime.now(UTC)))
