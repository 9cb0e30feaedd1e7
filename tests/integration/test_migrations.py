"""Migrations apply, revert and re-apply on SQLite and on PostgreSQL."""

from __future__ import annotations

from sqlalchemy import create_engine, inspect

from service.store.migrate import downgrade, upgrade
from service.store.models import Base

TABLES = {"designs", "sweeps", "campaigns", "campaign_evaluations", "jobs", "results", "api_keys", "workers", "exports",
          "claim_turns", "gradients"}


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


def test_stored_results_get_their_verdict_and_lose_a_feasible_without_a_structural_verdict(database_url: str) -> None:
    """0012: a result stored as feasible with no structural verdict (a form stage) becomes 'form only', its
    ``feasible`` false in the column and in its metrics; a sound structure stage stays feasible; a failed one
    is 'infeasible'; a layout stage is 'layout only'."""
    import json

    from sqlalchemy import text

    upgrade(database_url, "0011")
    engine = create_engine(database_url)
    rows = [  # id, feasible, stage, structurally_sound -> the verdict expected
        (1, True, "form", None, "form only"), (2, True, "structure", True, "feasible"),
        (3, False, "structure", False, "infeasible"), (4, True, "fabrication", None, "layout only"),
        (5, None, "form", None, None)]
    with engine.begin() as c:
        c.execute(text("INSERT INTO designs (id, hash, params, created_at) VALUES (1, 'h', '{}', :t)"),
                  {"t": "2026-12-21 00:00:00"})
        for rid, feasible, stage, sound, _ in rows:
            c.execute(text("INSERT INTO results (id, design_id, solver_version, status, metrics, created_at, feasible,"
                           " stage, structurally_sound) VALUES (:id, 1, :v, 'converged', :m, :t, :f, :s, :ss)"),
                      {"id": rid, "v": f"test-{rid}", "m": json.dumps({"feasible": feasible, "apex_height": 3.0}),
                       "t": "2026-12-21 00:00:00", "f": feasible, "s": stage, "ss": sound})
    engine.dispose()
    upgrade(database_url)
    engine = create_engine(database_url)
    with engine.connect() as c:
        got = {r[0]: r[1:] for r in c.execute(text("SELECT id, verdict, feasible, metrics FROM results"))}
    engine.dispose()
    for rid, _, _, _, verdict in rows:
        v, feasible, metrics = got[rid]
        metrics = json.loads(metrics) if isinstance(metrics, str) else metrics
        assert v == verdict, rid
        if verdict is not None:
            assert bool(feasible) is (verdict == "feasible") and metrics["feasible"] is (verdict == "feasible"), rid
            assert metrics["verdict"] == verdict and metrics["apex_height"] == 3.0
