"""Administration: database migrations and API keys."""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from service.cli.common import database, out

__all__ = ["apikey_create", "db_downgrade", "db_upgrade"]


def db_upgrade(revision: Annotated[str, typer.Argument()] = "head") -> None:
    """Apply migrations to KNITSHELL_DATABASE_URL."""
    from service.store.migrate import upgrade
    from service.store.settings import get_settings

    upgrade(get_settings().database_url, revision)
    out.print(f"database at {revision}")


def db_downgrade(revision: Annotated[str, typer.Argument()]) -> None:
    """Revert migrations down to REVISION (``base`` for an empty database)."""
    from service.store.migrate import downgrade
    from service.store.settings import get_settings

    downgrade(get_settings().database_url, revision)
    out.print(f"database at {revision}")


def apikey_create(name: Annotated[str, typer.Argument()]) -> None:
    """Create an API key; it is printed once and stored hashed."""
    from sqlalchemy.orm import Session

    from service.store.auth import create_key

    _, engine = database(migrate=False)
    with Session(engine) as session:
        token = create_key(session, name)
        session.commit()
    sys.stdout.write(token + "\n")
