"""The catalog of form-found shells: keyset pages, plot samples, Pareto fronts, CSV rows, one shell."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from sqlalchemy import Engine, and_, func, or_, select
from sqlalchemy.orm import Session

from core.engine.formpack import unpack_form
from core.explore.pareto import pareto_front
from core.shell.scorecard import by_name
from service.store import cursor as keyset
from service.store.filters import conditions
from service.store.models import METRIC_COLUMNS, Result
from service.store.models import Design as DesignRow
from service.store.requests import NUMERIC_FIELDS, CatalogError

__all__ = ["catalog_rows", "fields_info", "find_shell", "get_shell", "list_shells", "pareto", "sample_shells",
           "varying_columns"]


def list_shells(session: Session, *, filters: dict[str, Any], sort: str, order: str, limit: int,
                cursor: str | None, fields: list[str] | None) -> dict[str, Any]:
    """Keyset-paged catalog: filters ``min_X``/``max_X`` on numeric metrics, ``X=true|false`` on flags,
    ``sweep=ID`` for one sweep's shells; ``fields`` names metrics, design parameters or ``params``."""
    conds, errors = conditions(filters)
    if sort != "id" and sort not in METRIC_COLUMNS:
        errors.append(("sort", f"sort by id or a metric: {', '.join(sorted(METRIC_COLUMNS))}"))
    bad = [f for f in fields or () if f not in METRIC_COLUMNS and f not in NUMERIC_FIELDS and f not in ("params", "id")]
    if bad:
        errors.append(("fields", f"unknown fields {bad}; metrics: {', '.join(sorted(METRIC_COLUMNS))}; "
                                 f"parameters: {', '.join(sorted(NUMERIC_FIELDS))}; or params, id"))
    if errors:
        raise CatalogError(errors)
    key_col = Result.id if sort == "id" else getattr(Result, sort)
    desc = order == "desc"
    if sort != "id":
        conds.append(key_col.is_not(None))
    if cursor:
        conds.append(_after(key_col, sort, desc, cursor))
    ordering = [key_col.desc(), Result.id.desc()] if desc else [key_col.asc(), Result.id.asc()]
    if sort == "id":
        ordering = ordering[:1]
    stmt = (select(Result, DesignRow.params).join(DesignRow, DesignRow.id == Result.design_id)
            .where(*conds).order_by(*ordering).limit(limit + 1))
    rows: list[Any] = list(session.execute(stmt).all())
    items = [_item(res, params, fields) for res, params in rows[:limit]]
    next_cursor = None
    if len(rows) > limit:
        last = rows[limit - 1][0]
        next_cursor = keyset.encode([last.id if sort == "id" else getattr(last, sort), last.id])
    return {"items": items, "next_cursor": next_cursor}


def _after(key_col: Any, sort: str, desc: bool, cursor: str) -> Any:
    """The keyset condition: rows after the cursor's (sort value, id) in the page order."""
    value, last_id = keyset.decode(cursor, int if sort == "id" else METRIC_COLUMNS[sort])
    if sort == "id":
        return Result.id < last_id if desc else Result.id > last_id
    if desc:
        return or_(key_col < value, and_(key_col == value, Result.id < last_id))
    return or_(key_col > value, and_(key_col == value, Result.id > last_id))


def _item(res: Result, params: dict[str, Any], fields: list[str] | None) -> dict[str, Any]:
    """One shell of a page: the id, the metrics (those named in ``fields``), the design or its named parameters."""
    item: dict[str, Any] = {"id": res.id}
    for name in METRIC_COLUMNS:
        if not fields or name in fields:
            item[name] = getattr(res, name)
    if not fields or "params" in fields:
        item["params"] = params
    for name in fields or ():
        if name in NUMERIC_FIELDS:  # one design parameter, from the stored design
            item[name] = params.get(name)
    return item


def sample_shells(session: Session, filters: dict[str, Any], fields: list[str], limit: int) -> dict[str, Any]:
    """At most ``limit`` of the filtered shells for plots: all of them, or every k-th by id (a
    deterministic thinning, said in ``step``) when there are more; numeric metrics and design
    parameters, as columns."""
    conds, errors = conditions(filters)
    bad = [f for f in fields if f not in METRIC_COLUMNS and f not in NUMERIC_FIELDS]
    if bad:
        errors.append(("fields", f"unknown fields {bad}; metrics: {', '.join(sorted(METRIC_COLUMNS))}; "
                                 f"parameters: {', '.join(sorted(NUMERIC_FIELDS))}"))
    if errors:
        raise CatalogError(errors)
    total = int(session.scalar(select(func.count()).select_from(Result).where(*conds)) or 0)
    step = max(1, -(-total // limit))
    cols = [getattr(Result, f) if f in METRIC_COLUMNS else DesignRow.params[f].as_float() for f in fields]
    stmt = select(Result.id, *cols).where(*conds)
    if any(f not in METRIC_COLUMNS for f in fields):
        stmt = stmt.join(DesignRow, DesignRow.id == Result.design_id)
    if step > 1:
        stmt = stmt.where(Result.id % step == 0)
    rows = session.execute(stmt.order_by(Result.id).limit(limit)).all()
    return {"total": total, "step": step, "sampled": step > 1, "fields": fields,
            "columns": {"id": [r[0] for r in rows], **{f: [r[k + 1] for r in rows] for k, f in enumerate(fields)}}}


def fields_info() -> dict[str, Any]:
    """The metric columns with their kind (flag, int, float, text) and score-card entry, and the numeric
    design parameters the filters accept."""
    kinds = {"bool": "flag", "int": "int", "float": "float", "str": "text"}
    about = {k: by_name(k) for k in METRIC_COLUMNS}
    return {"metrics": {k: kinds[m.kind] for k, m in about.items()}, "parameters": sorted(NUMERIC_FIELDS),
            "about": {k: {"unit": m.unit, "description": m.description, "stage": m.stage, "better": m.better}
                      for k, m in about.items()}}


def pareto(session: Session, objectives: str, filters: dict[str, Any]) -> dict[str, Any]:
    """Non-dominated shells for 2 or 3 ``metric:max|min`` objectives among the filtered catalog."""
    specs = [o.strip() for o in objectives.split(",") if o.strip()]
    errors = []
    parsed: list[tuple[str, bool]] = []
    for spec in specs:
        name, _, sense = spec.partition(":")
        if name not in METRIC_COLUMNS or METRIC_COLUMNS[name] is bool:
            errors.append(("objectives", f"{name!r} is not a numeric metric"))
        elif sense not in ("", "max", "min"):
            errors.append(("objectives", f"{spec!r}: the sense is max or min"))
        else:
            parsed.append((name, sense != "min"))
    if not 2 <= len(specs) <= 3:
        errors.append(("objectives", "give 2 or 3 objectives, e.g. apex_height:max,petal_width:min"))
    if errors:
        raise CatalogError(errors)
    conds, bad = conditions(filters)
    if bad:
        raise CatalogError(bad)
    cols = [getattr(Result, n) for n, _ in parsed]
    rows = session.execute(select(Result.id, *cols).where(*conds, *[c.is_not(None) for c in cols])
                           .order_by(Result.id)).all()
    values = np.array([r[1:] for r in rows], dtype=float).reshape(len(rows), len(parsed))
    items = [{"id": r[0], **{n: r[k + 1] for k, (n, _) in enumerate(parsed)}} for r in rows]
    keep = pareto_front(values, [up for _, up in parsed])
    return {"objectives": [{"metric": n, "sense": "max" if up else "min"} for n, up in parsed],
            "considered": len(items), "items": [items[k] for k in keep]}


CATALOG_BATCH = 2000
"""Rows read per query while a bulk export streams."""


def _varying(engine: Engine, conds: list[Any], params: list[str], metrics: list[str]
             ) -> tuple[list[str], list[str]]:
    """The parameters and metrics that are not the same in every selected shell that has them (one aggregate
    query: each column's least and greatest value; a column set in some shells only, to one value, does not
    vary). A selection of fewer than two shells keeps every column."""
    from sqlalchemy import Integer, cast

    exprs: list[Any] = [DesignRow.params[p].as_float() for p in params]
    for m in metrics:
        column = getattr(Result, m)
        exprs.append(cast(column, Integer) if METRIC_COLUMNS[m] is bool else column)
    aggregates = [a for e in exprs for a in (func.min(e), func.max(e))]
    with Session(engine) as session:
        row = session.execute(select(func.count(), *aggregates).select_from(Result)
                              .join(DesignRow, DesignRow.id == Result.design_id).where(*conds)).one()
    total = int(row[0])
    if total < 2:
        return params, metrics
    varies = [row[1 + 2 * k] != row[2 + 2 * k] for k in range(len(exprs))]
    return ([p for p, v in zip(params, varies[:len(params)], strict=True) if v],
            [m for m, v in zip(metrics, varies[len(params):], strict=True) if v])


def varying_columns(engine: Engine, filters: dict[str, Any]) -> tuple[list[str], list[str]]:
    """The numeric design parameters and the metric columns that differ between the shells ``filters`` select
    (all of them when fewer than two are selected); a CatalogError for bad filters."""
    conds, errors = conditions(filters)
    if errors:
        raise CatalogError(errors)
    return _varying(engine, conds, sorted(NUMERIC_FIELDS), list(METRIC_COLUMNS))


def catalog_rows(engine: Engine, filters: dict[str, Any], batch: int = CATALOG_BATCH, *, varying: bool = False,
                 image_url: str | None = None) -> tuple[list[str], Iterator[list[list[Any]]]]:
    """Design Explorer CSV: ``in:`` columns for numeric design parameters, ``out:`` for metrics, and ``img``
    (``image_url`` with ``{id}`` for the shell's id) when given. With ``varying`` only the columns that differ
    between the selected shells (a one-variable sweep's CSV has one ``in:`` column). The header at once (a
    CatalogError for bad filters), and the rows in batches: each batch one short query of only the exported
    columns (never a form), paged by id, so an export of any size streams in constant memory and holds no
    connection between batches."""
    conds, errors = conditions(filters)
    if errors:
        raise CatalogError(errors)
    params = sorted(NUMERIC_FIELDS)
    metrics = list(METRIC_COLUMNS)
    if varying:
        params, metrics = _varying(engine, conds, params, metrics)
    header = ["id", *[f"in:{p}" for p in params], *[f"out:{m}" for m in metrics]]
    if image_url is not None:
        header.append("img")
    columns = [Result.id, *[getattr(Result, m) for m in metrics], DesignRow.params]

    def batches() -> Iterator[list[list[Any]]]:
        last = 0
        while True:
            with Session(engine) as session:
                rows = session.execute(select(*columns).join(DesignRow, DesignRow.id == Result.design_id)
                                       .where(*conds, Result.id > last).order_by(Result.id).limit(batch)).all()
            if not rows:
                return
            img = [] if image_url is None else [""]
            out = [[r[0], *[r[-1].get(p) for p in params], *r[1:-1], *img] for r in rows]
            if image_url is not None:
                for line in out:
                    line[-1] = image_url.format(id=line[0])
            yield out
            last = int(rows[-1][0])

    return header, batches()


def find_shell(session: Session, params: dict[str, Any]) -> int | None:
    """The catalog's shell of these (validated) design params at this solver version, if it has one: a read,
    nothing is stored."""
    from core.versions import SOLVER_VERSION
    from service.store.queue import design_hash

    return session.scalar(select(Result.id).join(DesignRow, DesignRow.id == Result.design_id)
                          .where(DesignRow.hash == design_hash(params), Result.solver_version == SOLVER_VERSION))


def get_shell(session: Session, shell_id: int) -> dict[str, Any] | None:
    res = session.get(Result, shell_id)
    if res is None:
        return None
    design = session.get(DesignRow, res.design_id)
    form = unpack_form(res.form) if res.form else None
    return {"id": res.id, "design_id": res.design_id, "solver_version": res.solver_version,
            "design": design.params if design else None, "metrics": res.metrics, "form": form}
