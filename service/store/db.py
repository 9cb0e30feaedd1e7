"""Engines: SQLite (WAL, busy timeout, foreign keys, BEGIN IMMEDIATE on request) or PostgreSQL."""

from __future__ import annotations

import os
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

__all__ = ["error_text", "make_engine", "make_sessionmaker", "is_sqlite"]

SQLITE_BUSY_MS = 30_000
"""How long a SQLite connection waits for a lock, ms (``KNITSHELL_SQLITE_BUSY_MS`` overrides it)."""


def error_text(exc: BaseException) -> str:
    """The database driver's own words for a failure (SQLAlchemy's wrapper stripped): one line, at
    most 200 characters, for logs and 503 details."""
    text = str(getattr(exc, "orig", None) or exc).strip()
    return (text.splitlines()[0] if text else type(exc).__name__)[:200]


def is_sqlite(engine: Engine) -> bool:
    return engine.dialect.name == "sqlite"


def make_engine(url: str, pool_size: int = 5, pool_timeout: float = 30.0) -> Engine:
    """``pool_size``: PostgreSQL connections kept open (as many again may open under load). A worker
    process needs two (its loop and its heartbeat): ``workers/loop.py`` asks for that, so a hundred
    hosts' workers stay within the server's ``max_connections`` (docs/operations/scale-out.md).
    ``pool_timeout``: how long a caller waits for a connection when all are taken (then
    ``sqlalchemy.exc.TimeoutError``: the API's 503)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        return create_engine(url, pool_pre_ping=True, pool_size=pool_size, max_overflow=pool_size,
                             pool_timeout=pool_timeout)
    if parsed.database and parsed.database != ":memory:":
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
    busy_ms = int(os.environ.get("KNITSHELL_SQLITE_BUSY_MS", SQLITE_BUSY_MS))
    engine = create_engine(url, connect_args={"timeout": busy_ms / 1000, "check_same_thread": False},
                           **({} if parsed.database in (None, "", ":memory:") else
                              {"pool_size": pool_size, "max_overflow": 2 * pool_size, "pool_timeout": pool_timeout}))

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_conn, _record):  # type: ignore[no-untyped-def]
        dbapi_conn.isolation_level = None  # SQLAlchemy emits BEGIN itself (below)
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA busy_timeout={busy_ms}")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA synchronous=NORMAL")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):  # type: ignore[no-untyped-def]
        # writers that read first (claims) take the write lock up front: no SQLITE_BUSY mid-way
        conn.exec_driver_sql("BEGIN IMMEDIATE" if conn.get_execution_options().get("immediate") else "BEGIN")

    return engine


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)
