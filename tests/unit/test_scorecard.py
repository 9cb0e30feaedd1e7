"""The score card (core.shell.scorecard) owns every metric name: the store's columns, the API's
response model and filters, the CLI's structural table, the campaigns' fabrication-only objectives,
the dashboard's units and an evaluation's metrics are all derived from it, and pinned together here."""

from __future__ import annotations

import re
import typing
from pathlib import Path

import pytest
from sqlalchemy import Boolean, Float, Integer, String

from core.shell.scorecard import COLUMNS, ERROR_METRICS, METRICS, Metrics, by_name, metrics_of_stage

ROOT = Path(__file__).resolve().parents[2]


def test_every_metric_is_named_once_with_a_known_kind_and_stage() -> None:
    names = [m.name for m in METRICS]
    assert len(names) == len(set(names))
    assert set(typing.get_type_hints(Metrics)) == set(names)
    for m in METRICS:
        assert m.description and m.kind in ("bool", "int", "float", "str", "list", "dict")
        assert m.better in (None, "higher", "lower")
        assert not m.column or m.kind in ("bool", "int", "float", "str"), m.name
    for name in ERROR_METRICS:
        assert by_name(name).kind == "float" and by_name(name).stage == "form"
    with pytest.raises(KeyError, match="unknown metric 'colour'; metrics: "):
        by_name("colour")


def test_the_catalog_columns_are_the_score_cards_columns() -> None:
    from service.store.models import METRIC_COLUMNS, Result

    assert METRIC_COLUMNS == COLUMNS
    sql = {bool: Boolean, int: Integer, float: Float, str: String}
    table = Result.__table__.columns
    for name, kind in COLUMNS.items():
        assert name in table, f"score card column {name} has no column in results (a migration is missing)"
        assert isinstance(table[name].type, sql[kind]), name
    stored = {c.name for c in table} - {"id", "design_id", "solver_version", "metrics", "form", "created_at"}
    assert stored == set(COLUMNS), stored ^ set(COLUMNS)


def test_the_api_the_cli_and_the_campaigns_read_the_score_card() -> None:
    from core.explore.objective import FABRICATION_METRICS
    from service.api.schemas import ShellItem
    from service.cli.design import STRUCTURAL
    from service.store.shells import fields_info

    assert set(COLUMNS) <= set(ShellItem.model_fields)
    assert ShellItem.model_fields["apex_height"].description.startswith(by_name("apex_height").description)
    assert set(STRUCTURAL) == {n for n in metrics_of_stage("structure") if by_name(n).kind != "dict"}
    assert FABRICATION_METRICS == {n for n in metrics_of_stage("pattern", "fabrication") if by_name(n).kind != "str"}
    info = fields_info()
    assert set(info["metrics"]) == set(COLUMNS) == set(info["about"])
    assert info["about"]["max_knit_tension"]["unit"] == "N/m" and info["metrics"]["status"] == "text"


def test_the_dashboard_takes_its_units_from_the_score_card() -> None:
    app = (ROOT / "service" / "dashboard" / "app.js").read_text()
    assert "fields.about" in app
    assert not re.search(r"\bUNITS\s*=", app), "the dashboard has a list of its own"


def test_an_evaluation_reports_only_score_card_metrics() -> None:
    from core.shell import evaluate, preset

    ev = evaluate(preset("pavilion-2019-linear"), compute="form")
    assert set(ev.metrics) <= {m.name for m in METRICS}, set(ev.metrics) - {m.name for m in METRICS}
    assert {"apex_height", "feasible", "status", "fabricable"} <= set(ev.metrics)
    hints = typing.get_type_hints(Metrics)
    for name, value in ev.metrics.items():
        kind = by_name(name).python_type
        assert value is None or isinstance(value, kind) or (kind is float and isinstance(value, int)), \
            (name, value, hints[name])
