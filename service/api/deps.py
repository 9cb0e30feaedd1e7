"""Shared dependencies: the database session and the API-key checks."""

from __future__ import annotations

import math
import threading
import time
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
    request.state.key_scope = None if info is None else info[1]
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


class Downloads:
    """The server's download slots: at most ``total`` streams at once, ``per_key`` of them one key's."""

    def __init__(self, total: int, per_key: int) -> None:
        self.total, self.per_key = total, per_key
        self.held: dict[int | None, int] = {}
        self.lock = threading.Lock()

    def take(self, key_id: int | None) -> Slot:
        """A slot for this key, or an HTTPException at once: 429 past the key's share (its own limit), 503
        past the server's (everyone's)."""
        with self.lock:
            mine, everyone = self.held.get(key_id, 0), sum(self.held.values())
            if mine >= self.per_key:
                raise HTTPException(status_code=429, detail=f"this key has {mine} downloads streaming, the most one "
                                                            "key may (KNITSHELL_MAX_DOWNLOADS_PER_KEY): try again "
                                                            "when one ends", headers={"Retry-After": "5"})
            if everyone >= self.total:
                raise HTTPException(status_code=503, detail="every download slot is busy: try again shortly "
                                                            "(KNITSHELL_MAX_CONCURRENT_DOWNLOADS)",
                                    headers={"Retry-After": "5"})
            self.held[key_id] = mine + 1
        return Slot(self, key_id)

    def give_back(self, key_id: int | None) -> None:
        with self.lock:
            self.held[key_id] -= 1
            if not self.held[key_id]:
                del self.held[key_id]


class Slot:
    """One download slot, held until the stream ends (released once, by the stream's end or by the
    response's background task when the client left first)."""

    def __init__(self, downloads: Downloads, key_id: int | None) -> None:
        self._downloads, self._key, self._held = downloads, key_id, True
        self._lock = threading.Lock()

    def release(self) -> None:
        with self._lock:
            if self._held:
                self._held = False
                self._downloads.give_back(self._key)


def download_slot(request: Request) -> Slot:
    """A download slot of the asking key (``request.state.key_id``): at most ``max_concurrent_downloads``
    streams per server process, ``max_downloads_per_key`` of them one key's, each holding one piece of its
    file in memory."""
    downloads: Downloads = request.app.state.downloads
    return downloads.take(getattr(request.state, "key_id", None))


class Buckets:
    """Token buckets of costly requests, one per API key (per client address without one): ``rate`` a second
    on average, ``burst`` at once. A CSV catalog decodes every design's parameters and a knit export's
    options are checked against the shell's pattern: tens of milliseconds of the server's CPU each, which
    a client could otherwise ask for as fast as it likes."""

    def __init__(self, rate: float, burst: int) -> None:
        self.rate, self.burst = rate, float(burst)
        self.tokens: dict[object, tuple[float, float]] = {}
        self.lock = threading.Lock()

    def take(self, who: object) -> float:
        """0 when the request may go, else the seconds until a token is back."""
        now = time.monotonic()
        with self.lock:
            tokens, then = self.tokens.get(who, (self.burst, now))
            tokens = min(self.burst, tokens + (now - then) * self.rate)
            if tokens < 1.0:
                self.tokens[who] = (tokens, now)
                return (1.0 - tokens) / self.rate
            self.tokens[who] = (tokens - 1.0, now)
            if len(self.tokens) > 10_000:  # forget full buckets (a client gone quiet)
                self.tokens = {k: v for k, v in self.tokens.items() if v[0] < self.burst}
            return 0.0


def costly(request: Request, _: Annotated[None, Depends(exporter)]) -> None:
    """A costly request (a knit export, a download, a CSV or Parquet catalog) takes a token of its key's bucket
    (its address's without a key): 429 with Retry-After when it is empty."""
    key = getattr(request.state, "key_id", None)
    charge(request, key)


def charge(request: Request, key: int | None) -> None:
    """Take a token for a costly request of ``key`` (None: the client's address), or raise the 429."""
    who: object = key if key is not None else ("address", request.client.host if request.client else "")
    wait = request.app.state.costly.take(who)
    if wait:
        raise HTTPException(status_code=429, detail=f"too many costly requests (exports, downloads, catalogs) "
                                                    f"from this {'key' if key is not None else 'address'}: at most "
                                                    "KNITSHELL_COSTLY_PER_SECOND a second on average",
                            headers={"Retry-After": str(max(1, math.ceil(wait)))})


WriteKey = Depends(require_key)
ReadKey = Depends(reader)
ExportKey = Depends(exporter)
CostlyKey = Depends(costly)


