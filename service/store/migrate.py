"""Apply or revert the Alembic migrations of the ``migrations`` package (a checkout's ``migrations/``, or the
copy an installed wheel ships) for a database URL."""

from __future__ import annotations

from pathlib import Path

from alembic import command
from alembic.config import Config

import migrations

__all__ = ["upgrade", "downgrade", "MIGRATIONS"]

MIGRATIONS = Path(migrations.__file__).resolve().parent


def _config(url: str) -> Config:
    cfg = Config(str(MIGRATIONS / "alembic.ini"))
    cfg.set_main_option("script_location", str(MIGRATIONS))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    command.upgrade(_config(url), revision)


def downgrade(url: str, revision: str) -> None:
    command.downgrade(_config(url), revision)
