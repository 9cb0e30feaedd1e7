"""The one task: evaluate a design with ``core`` and shape the result row. No database here."""

from __future__ import annotations

import json
import math
import zlib
from typing import Any

from core.design import Design
from core.evaluate import evaluate
from core.solve import SOLVER_VERSION
from service.models import METRIC_COLUMNS

__all__ = ["run_design"]


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def run_design(params: dict[str, Any]) -> dict[str, Any]:
    """Evaluate; returns the columns of a ``results`` row."""
    ev = evaluate(Design.model_validate(params))
    metrics = {k: _clean(v) for k, v in ev.metrics.items()}
    metrics["reasons"] = ev.reasons
    row: dict[str, Any] = {k: metrics.get(k) for k in METRIC_COLUMNS}
    row.update(solver_version=SOLVER_VERSION, status=str(metrics.get("status", "")), metrics=metrics,
               form=zlib.compress(json.dumps(ev.form_json()).encode(), 6))
    return row
