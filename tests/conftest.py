"""Real databases for the service tests: a temporary SQLite file and a fresh PostgreSQL database
on this machine's server (127.0.0.1:5432, trust auth), dropped afterwards."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.store.migrate import upgrade
from tests.support.pg import temporary_database


def pytest_configure(config: pytest.Config) -> None:
    """No test touches the user's own catalog: a command that falls back on the default data folder
    (``KNITSHELL_DATA_DIR``, else ``~/.local/share/knitshell``) gets a temporary one, for this run."""
    if "KNITSHELL_DATA_DIR" not in os.environ:
        os.environ["KNITSHELL_DATA_DIR"] = tempfile.mkdtemp(prefix="knitshell-test-data-")


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'catalog.db'}"


@pytest.fixture
def postgres_url() -> Iterator[str]:
    with temporary_database() as url:
        yield url


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'catalog.db'}"
    return str(request.getfixturevalue("postgres_url"))


@pytest.fixture
def migrated(database_url: str) -> str:
    upgrade(database_url)
    return database_url
