"""Catalog filters as SQL: ``min_X``/``max_X``/``X`` on metrics and design parameters,
``sweep=ID`` and ``campaign=ID``; the errors of those that are not valid."""

from __future__ import annotations

import math
from typing import Any

from sqlalchemy import select

from core.versions import SOLVER_VERSION
from service.store.models import METRIC_COLUMNS, Job, Result
from service.store.models import Design as DesignRow
from service.store.requests import NUMERIC_FIELDS

__all__ = ["conditions"]


def conditions(filters: dict[str, Any]) -> tuple[list[Any], list[tuple[str, str]]]:
    """SQL conditions for catalog filters, and the errors of the filters that are not valid."""
    errors = []
    conds = [Result.solver_version == SOLVER_VERSION]
    filters = dict(filters)
    for group, column in (("sweep", Job.sweep_id), ("campaign", Job.campaign_id)):
        ident = filters.pop(group, None)
        if ident is None:
            continue
        try:
            number = int(ident)
            if not 1 <= number <= 2**31 - 1:
                raise ValueError
            conds.append(Result.design_id.in_(select(Job.design_id).where(column == number)))
        except ValueError:
            errors.append((group, f"must be a {group} id from 1 to 2147483647, got {str(ident)[:40]!r}"))
    for key, value in filters.items():
        name = key[4:] if key[:4] in ("min_", "max_") else key
        if name not in METRIC_COLUMNS and name in NUMERIC_FIELDS:
            param = DesignRow.params[name].as_float()
            try:
                bound = _number(value)
            except ValueError:
                errors.append((key, f"must be a finite number, got {str(value)[:40]!r}"))
                continue
            test = param >= bound if key.startswith("min_") else param <= bound if key.startswith("max_") else (
                param == bound)
            conds.append(Result.design_id.in_(select(DesignRow.id).where(test)))
            continue
        if name not in METRIC_COLUMNS:
            errors.append((key, f"unknown filter; metrics: {', '.join(sorted(METRIC_COLUMNS))}; "
                                f"parameters: {', '.join(sorted(NUMERIC_FIELDS))}"))
            continue
        col = getattr(Result, name)
        kind = METRIC_COLUMNS[name]
        try:
            conds.append(_compare(col, kind, key, name, value))
        except ValueError:
            errors.append((key, f"must be a finite number, got {str(value)[:40]!r}"))
    return conds, errors


def _number(value: Any) -> float:
    """A finite float of magnitude at most 1e300, else ValueError (NaN and inf filter nothing)."""
    number = float(value)
    if not math.isfinite(number) or abs(number) > 1e300:
        raise ValueError(value)
    return number


def _compare(col: Any, kind: type, key: str, name: str, value: Any) -> Any:
    """The condition of one metric filter: equality for a text metric (any of comma-separated values:
    ``verdict=feasible,form only``) or a yes/no one, else a bound."""
    if kind is str and key == name:
        values = [v.strip() for v in str(value).split(",")]
        return col == values[0] if len(values) == 1 else col.in_(values)
    if kind is bool and key == name:
        return col.is_(str(value).lower() in ("1", "true", "yes"))
    if key.startswith("min_"):
        return col >= _number(value)
    if key.startswith("max_"):
        return col <= _number(value)
    return col == _number(value)
