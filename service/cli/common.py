"""What every command shares: the consoles, failing with a message, reading a design from
FILE or ``--preset``, the database set-up, and local worker processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import typer
from rich.console import Console

if TYPE_CHECKING:
    from sqlalchemy.engine import Engine

    from core.shell.design import Design
    from service.store.settings import Settings

__all__ = ["database", "design_from", "err", "fail", "fail_fields", "load_json", "local_workers", "out",
           "read_input", "stop_before_start"]

# piped or captured, rich would cut tables at 80 columns: a wide page unless COLUMNS says otherwise
_WIDTH = None if sys.stdout.isatty() or os.environ.get("COLUMNS") else 200
out = Console(width=_WIDTH)
err = Console(stderr=True)


def fail(message: str, code: int = 2) -> NoReturn:
    """Print ``error: message`` on stderr and exit with ``code`` (2: bad input)."""
    err.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)  # the terminal wraps, not rich
    raise typer.Exit(code)


def fail_fields(what: str, errors: list[tuple[str, str]]) -> NoReturn:
    """Exit 2 with one line per (field, message)."""
    fail(f"invalid {what}\n  " + "\n  ".join(f"{loc}: {msg}" for loc, msg in errors))


def load_json(path: Path) -> object:
    try:
        text = path.read_text()
    except OSError as exc:
        fail(f"cannot read {path}: {exc.strerror}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        fail(f"{path} is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")
    except RecursionError:
        fail(f"{path}: JSON nested too deeply")
    except ValueError as exc:  # an integer of more than 4,300 digits (Python's conversion limit)
        fail(f"{path} holds a number too long to read: {str(exc).split(';')[0]}")
    except UnicodeDecodeError as exc:
        fail(f"{path} is not UTF-8 text: {exc.reason}")


def read_input(file: Path | None, preset_name: str | None) -> tuple[object, str]:
    """The JSON a command was given (FILE, or ``{"preset": NAME}`` for ``--preset``) and its name."""
    if (file is None) == (preset_name is None):
        fail("give a FILE or --preset NAME (one of them)")
    if preset_name is not None:
        return {"preset": preset_name}, preset_name
    assert file is not None
    return load_json(file), file.stem


def design_from(data: object, resolution: float | None = None) -> Design:
    """A design from ``{"design": {...}}``, ``{"preset": NAME, "overrides": {...}}`` or a bare design;
    ``resolution`` (m) sets its ``membrane_resolution``."""
    from pydantic import ValidationError

    from core.shell.design import Design
    from core.shell.presets import PRESETS

    if isinstance(data, dict) and "preset" in data:
        name = data["preset"]
        if name not in PRESETS:
            fail(f"preset: unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))}")
        data = {**PRESETS[name], **data.get("overrides", {})}
    elif isinstance(data, dict) and "design" in data:
        data = data["design"]
    if resolution is not None and isinstance(data, dict):
        data = {**data, "membrane_resolution": resolution}
    try:
        return Design.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(p) for p in e['loc']) or 'design'}: {e['msg']}" for e in exc.errors()]
        fail("invalid design\n  " + "\n  ".join(lines))


def database(*, migrate: bool = True) -> tuple[Settings, Engine]:
    """The settings and an engine on ``KNITSHELL_DATABASE_URL``, migrated to head first."""
    from service.store.db import make_engine
    from service.store.migrate import upgrade
    from service.store.settings import get_settings

    settings = get_settings()
    if migrate:
        upgrade(settings.database_url)
        return settings, make_engine(settings.database_url)
    engine = make_engine(settings.database_url) if settings.sqlite_path is None or settings.sqlite_path.exists() \
        else None
    if engine is None or not _migrated(engine):
        where = settings.sqlite_path or _safe_url(settings.database_url)
        fail(f"no catalog at {where}: `knitshell db upgrade` (or `knitshell run`) creates it; "
             "KNITSHELL_DATA_DIR or KNITSHELL_DATABASE_URL names another", code=1)
    return settings, engine


def _migrated(engine: Engine) -> bool:
    """The database holds a catalog (Alembic has stamped it)."""
    from sqlalchemy import inspect
    from sqlalchemy.exc import OperationalError

    try:
        return inspect(engine).has_table("alembic_version")
    except OperationalError as exc:
        fail(f"cannot reach the catalog: {str(exc.orig).strip().splitlines()[0][:200]}", code=1)


def _safe_url(url: str) -> str:
    """The URL without its password."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def stop_before_start() -> threading.Event:
    """SIGTERM or SIGINT during the imports and migrations of a start-up is a clean stop (exit 0),
    not a death by signal: the loop's own handlers take over once it runs."""
    import signal

    early = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: early.set())
    return early


@contextmanager
def local_workers(n: int, *, max_idle: float | None, quiet: bool = False) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``n`` worker processes on this machine for the duration of a command, then stopped. ``max_idle``: each also
    exits after that many idle seconds (None: only when stopped)."""
    stdout = subprocess.DEVNULL if quiet else None
    idle = [] if max_idle is None else ["--max-idle", str(max_idle)]
    procs = [subprocess.Popen([sys.executable, "-m", "service.cli", "worker", *idle], stdout=stdout)
             for _ in range(n)]
    try:
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            p.wait(timeout=60)
