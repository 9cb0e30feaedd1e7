"""Migrations apply, revert and re-apply on SQLite and on PostgreSQL."""

from __future__ import annotations

from sqlalchemy import create_engine, inspect

from service.store.migrate import downgrade, upgrade
from service.store.models import Base

TABLES = {"designs", "sweeps", "campaigns", "campaign_evaluations", "jobs", "results", "api_keys", "workers", "exports"}


def _tables(url: str) -> set[str]:
    engine = create_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade(database_url: str) -> None:
    upgrade(database_url)
    assert _tables(database_url) == TABLES
    downgrade(database_url, "base")
    assert _tables(database_url) == set()
    upgrade(database_url)
    assert _tables(database_url) == TABLES


def test_migration_matches_the_models(database_url: str) -> None:
    upgrade(database_url)
    engine = create_engine(database_url)
    insp = inspect(engine)
    for table in Base.metadata.sorted_tables:
        migrated = {c["name"] for c in insp.get_columns(table.name)}
        assert migrated == set(table.columns.keys()), table.name
    engine.dispose()
