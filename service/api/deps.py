"""Shared dependencies: the database session and the API-key checks."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Path, Request
from sqlalchemy.orm import Session

from service.store.auth import key_info
from service.store.settings import Settings


def get_session(request: Request) -> Iterator[Session]:
    with request.app.state.sessions() as session:
        yield session


def begin_write(session: Session) -> None:
    """Begin a route's writing transaction with SQLite's write lock (BEGIN IMMEDIATE; PostgreSQL
    ignores the option): a deferred transaction that read first cannot take the lock later when
    another writer committed meanwhile (SQLITE_BUSY at once, no busy timeout). Called first in the
    route, which commits before it returns: the lock is taken and released on one of the server's
    threads (see ``_key``)."""
    if session.in_transaction():
        session.rollback()
    session.connection(execution_options={"immediate": True})


@contextmanager
def writing(session: Session) -> Iterator[Session]:
    """A route's write transaction: SQLite's write lock first (:func:`begin_write`), committed when the
    block ends, rolled back when it raises; the exception goes on to its handler (a CatalogError is a
    422, a QuotaExceeded a 429: :mod:`service.api.errors`). Nothing already stored is lost."""
    begin_write(session)
    try:
        yield session
    except BaseException:
        session.rollback()
        raise
    session.commit()


SessionDep = Annotated[Session, Depends(get_session)]
RowId = Annotated[int, Path(ge=1, le=2**31 - 1, description="a row id (the id columns are INTEGER)")]


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]


def _key(session: Session, token: str | None) -> tuple[int, str] | None:
    """The key's (id, scope), in a transaction of its own: a dependency runs on one of the server's
    threads and the route on another, so no lock may be held from one to the other (a crowd of
    requests holding every thread while waiting for it would deadlock the server until SQLite's
    busy timeout)."""
    try:
        return key_info(session, token)
    finally:
        session.commit()


def require_key(request: Request, session: SessionDep, x_api_key: Annotated[str | None, Header()] = None) -> None:
    info = _key(session, x_api_key)
    if info is None:
        raise HTTPException(status_code=401, detail="a valid X-API-Key header is needed for writes")
    request.state.key_id, scope = info
    request.state.key_scope = scope
    if scope == "read":
        raise HTTPException(status_code=403, detail="this key's scope is read: writes need a write or admin key")


def reader(session: SessionDep, settings: SettingsDep, x_api_key: Annotated[str | None, Header()] = None) -> None:
    if settings.reads_need_key and _key(session, x_api_key) is None:
        raise HTTPException(status_code=401, detail="reads are closed: a valid X-API-Key header is needed")


def exporter(request: Request, session: SessionDep, settings: SettingsDep,
             x_api_key: Annotated[str | None, Header()] = None) -> None:
    """Knit exports and bulk downloads cost seconds to minutes of CPU or a whole table's read: a
    key (any scope) by default (``exports_need_key``). The key's id lands in ``request.state``."""
    info = _key(session, x_api_key)
    request.state.key_id = None if info is None else info[0]
    if (settings.exports_need_key or settings.reads_need_key) and info is None:
        raise HTTPException(status_code=401, detail="exports need a valid X-API-Key header")


@contextmanager
def export_slot(request: Request) -> Iterator[None]:
    """One of the server's ``max_concurrent_exports`` slots, or a 503 with Retry-After at once:
    excess exports wait on the client's side, not in the server's memory and pool."""
    slots: threading.BoundedSemaphore = request.app.state.export_slots
    if not slots.acquire(blocking=False):
        raise HTTPException(status_code=503, detail="every export slot is busy: try again shortly",
                            headers={"Retry-After": "5"})
    try:
        yield
    finally:
        slots.release()


WriteKey = Depends(require_key)
ReadKey = Depends(reader)
ExportKey = Depends(exporter)


