"""All catalog queries of the API and the CLI: jobs, sweeps, shells, health."""

from __future__ import annotations

import base64
import json
import time
from datetime import UTC, datetime, timedelta
from typing import Any

from pydantic import ValidationError
from sqlalchemy import and_, func, or_, select
from sqlalchemy.orm import Session

from core.design import Design
from core.formpack import unpack_form
from core.sampling import sample
from core.solve import SOLVER_VERSION
from service.models import METRIC_COLUMNS, Campaign, Job, JobStatus, Result, Sweep
from service.models import Design as DesignRow
from workers.queue import enqueue, enqueue_invalid

__all__ = ["CatalogError", "submit_design", "submit_sweep", "job_status", "sweep_progress",
           "list_shells", "get_shell", "health", "design_from_request", "pareto", "export_rows"]


class CatalogError(ValueError):
    """Bad request content: ``errors`` are (location, message) pairs."""

    def __init__(self, errors: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"{loc}: {msg}" for loc, msg in errors))
        self.errors = errors


def design_from_request(design: dict[str, Any] | None, preset: str | None,
                        overrides: dict[str, Any] | None, where: str = "design") -> Design:
    from core.presets import PRESETS

    if (design is None) == (preset is None):
        raise CatalogError([(where, "give either design or preset")])
    if preset is not None:
        if preset not in PRESETS:
            raise CatalogError([("preset", f"unknown preset {preset!r}; presets: {', '.join(sorted(PRESETS))}")])
        data = {**PRESETS[preset], **(overrides or {})}
    else:
        data = {**(design or {}), **(overrides or {})}
    try:
        return Design.model_validate(data)
    except ValidationError as exc:
        raise CatalogError([(".".join([where, *map(str, e["loc"])]), e["msg"]) for e in exc.errors()]) from None


def submit_design(session: Session, design: Design) -> Job:
    return enqueue(session, design.model_dump(mode="json"))


NUMERIC_FIELDS = {name for name, f in Design.model_fields.items() if f.annotation in (int, float)}
INTEGER_FIELDS = frozenset(name for name, f in Design.model_fields.items() if f.annotation is int)


def submit_sweep(session: Session, base: Design, vary: dict[str, list[float]], method: str, n: int,
                 seed: int, max_points: int) -> Sweep:
    errors = []
    for name, rng in vary.items():
        if name not in NUMERIC_FIELDS:
            choices = ", ".join(sorted(NUMERIC_FIELDS))
            errors.append((f"vary.{name}", f"not a numeric design parameter; one of {choices}"))
        elif len(rng) != 2 or not rng[0] <= rng[1]:
            errors.append((f"vary.{name}", "must be [low, high] with low <= high"))
    if not vary:
        errors.append(("vary", "name at least one parameter"))
    if n > max_points:
        errors.append(("n", f"at most {max_points} points a sweep (got {n})"))
    if errors:
        raise CatalogError(errors)
    for name, rng in vary.items():
        for end, value in zip(("low", "high"), rng, strict=True):
            problem = _field_bound_violation(name, value)
            if problem:
                errors.append((f"vary.{name}", f"{end} {value}: {problem}"))
    if errors:
        raise CatalogError(errors)
    points = sample({k: (float(v[0]), float(v[1])) for k, v in vary.items()}, method=method,  # type: ignore[arg-type]
                    n=n, seed=seed, integer=INTEGER_FIELDS)
    base_params = base.model_dump(mode="json")
    sweep = Sweep(spec={"base": base_params, "vary": vary, "method": method, "n": n, "seed": seed}, n=len(points))
    session.add(sweep)
    session.flush()
    for point in points:
        params = {**base_params, **point}
        try:
            design = Design.model_validate(params)
        except ValidationError as exc:
            # inside the ranges but not a consistent design: recorded as a failed point, with why
            reason = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'design'}: {e['msg']}" for e in exc.errors())
            enqueue_invalid(session, params, f"invalid design: {reason}", sweep_id=sweep.id)
            continue
        enqueue(session, design.model_dump(mode="json"), sweep_id=sweep.id)
    return sweep


def _field_bound_violation(name: str, value: float) -> str | None:
    """The per-field limit (ge/gt/le/lt) a value breaks, as text; None when within."""
    for meta in Design.model_fields[name].metadata:
        for attr, test, word in (("ge", lambda v, b: v >= b, ">="), ("gt", lambda v, b: v > b, ">"),
                                 ("le", lambda v, b: v <= b, "<="), ("lt", lambda v, b: v < b, "<")):
            bound = getattr(meta, attr, None)
            if bound is not None and not test(value, bound):
                return f"{name} must be {word} {bound}"
    return None


def _iso(value: datetime | None) -> str | None:
    return value.isoformat() if value is not None else None


def job_status(session: Session, job_id: int) -> dict[str, Any] | None:
    job = session.get(Job, job_id)
    if job is None:
        return None
    result_id = session.scalar(select(Result.id).where(Result.design_id == job.design_id,
                                                       Result.solver_version == SOLVER_VERSION))
    return {"id": job.id, "status": job.status, "design_id": job.design_id, "sweep_id": job.sweep_id,
            "attempts": job.attempts, "error": job.error, "created_at": _iso(job.created_at),
            "started_at": _iso(job.started_at), "finished_at": _iso(job.finished_at),
            "result": f"/api/v1/shells/{result_id}" if result_id is not None and job.status == JobStatus.DONE else None}


def sweep_progress(session: Session, sweep_id: int) -> dict[str, Any] | None:
    sweep = session.get(Sweep, sweep_id)
    if sweep is None:
        return None
    counts = dict(session.execute(select(Job.status, func.count()).where(Job.sweep_id == sweep_id)
                                  .group_by(Job.status)).all())
    feasible = session.scalar(
        select(func.count()).select_from(Job).join(Result, and_(Result.design_id == Job.design_id,
                                                                Result.solver_version == SOLVER_VERSION))
        .where(Job.sweep_id == sweep_id, Job.status == JobStatus.DONE, Result.feasible.is_(True))) or 0
    done = counts.get(JobStatus.DONE, 0)
    failed = counts.get(JobStatus.FAILED, 0)
    created = sweep.created_at if sweep.created_at.tzinfo else sweep.created_at.replace(tzinfo=UTC)
    last = session.scalar(select(func.max(Job.finished_at)).where(Job.sweep_id == sweep_id))
    if last is not None and last.tzinfo is None:
        last = last.replace(tzinfo=UTC)
    elapsed = max(((last or datetime.now(UTC)) - created).total_seconds(), 1e-3)
    rate = done / elapsed if done else 0.0  # computed designs; invalid points fail at once
    left = sweep.n - done - failed
    return {"id": sweep.id, "n": sweep.n, "queued": counts.get(JobStatus.QUEUED, 0),
            "running": counts.get(JobStatus.RUNNING, 0), "done": done, "failed": failed,
            "feasible": int(feasible), "rate_per_s": rate,
            "eta_s": 0.0 if not left else (left / rate if rate > 0 else None)}


def _encode(values: list[Any]) -> str:
    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode()


def _decode(cursor: str) -> list[Any]:
    try:
        values = json.loads(base64.urlsafe_b64decode(cursor.encode()))
        assert isinstance(values, list) and len(values) == 2
        return values
    except Exception:  # noqa: BLE001
        raise CatalogError([("cursor", "not a cursor this API returned")]) from None


def _conditions(filters: dict[str, Any]) -> tuple[list[Any], list[tuple[str, str]]]:
    """SQL conditions for catalog filters, and the errors of the filters that are not valid."""
    errors = []
    conds = [Result.solver_version == SOLVER_VERSION]
    filters = dict(filters)
    for group, column in (("sweep", Job.sweep_id), ("campaign", Job.campaign_id)):
        ident = filters.pop(group, None)
        if ident is None:
            continue
        try:
            conds.append(Result.design_id.in_(select(Job.design_id).where(column == int(ident))))
        except ValueError:
            errors.append((group, f"must be a {group} id, got {ident!r}"))
    for key, value in filters.items():
        name = key[4:] if key[:4] in ("min_", "max_") else key
        if name not in METRIC_COLUMNS and name in NUMERIC_FIELDS:
            param = DesignRow.params[name].as_float()
            try:
                bound = float(value)
            except ValueError:
                errors.append((key, f"must be a number, got {value!r}"))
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
            if kind is bool and key == name:
                conds.append(col.is_(str(value).lower() in ("1", "true", "yes")))
            elif key.startswith("min_"):
                conds.append(col >= float(value))
            elif key.startswith("max_"):
                conds.append(col <= float(value))
            else:
                conds.append(col == float(value))
        except ValueError:
            errors.append((key, f"must be a number, got {value!r}"))
    return conds, errors


def list_shells(session: Session, *, filters: dict[str, Any], sort: str, order: str, limit: int,
                cursor: str | None, fields: list[str] | None) -> dict[str, Any]:
    """Keyset-paged catalog: filters ``min_X``/``max_X`` on numeric metrics, ``X=true|false`` on flags,
    ``sweep=ID`` for one sweep's shells; ``fields`` names metrics, design parameters or ``params``."""
    conds, errors = _conditions(filters)
    if sort != "id" and sort not in METRIC_COLUMNS:
        errors.append(("sort", f"sort by id or a metric: {', '.join(sorted(METRIC_COLUMNS))}"))
    if fields:
        bad = [f for f in fields if f not in METRIC_COLUMNS and f not in NUMERIC_FIELDS and f not in ("params", "id")]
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
        value, last_id = _decode(cursor)
        if sort == "id":
            conds.append(Result.id < last_id if desc else Result.id > last_id)
        elif desc:
            conds.append(or_(key_col < value, and_(key_col == value, Result.id < last_id)))
        else:
            conds.append(or_(key_col > value, and_(key_col == value, Result.id > last_id)))
    ordering = [key_col.desc(), Result.id.desc()] if desc else [key_col.asc(), Result.id.asc()]
    if sort == "id":
        ordering = ordering[:1]
    stmt = (select(Result, DesignRow.params).join(DesignRow, DesignRow.id == Result.design_id)
            .where(*conds).order_by(*ordering).limit(limit + 1))
    rows: list[Any] = list(session.execute(stmt).all())
    items = []
    for res, params in rows[:limit]:
        item: dict[str, Any] = {"id": res.id}
        for name in METRIC_COLUMNS:
            if not fields or name in fields:
                item[name] = getattr(res, name)
        if not fields or "params" in fields:
            item["params"] = params
        for name in fields or ():
            if name in NUMERIC_FIELDS:  # one design parameter, from the stored design
                item[name] = params.get(name)
        items.append(item)
    next_cursor = None
    if len(rows) > limit:
        last = rows[limit - 1][0]
        next_cursor = _encode([last.id if sort == "id" else getattr(last, sort), last.id])
    return {"items": items, "next_cursor": next_cursor}


def sample_shells(session: Session, filters: dict[str, Any], fields: list[str], limit: int) -> dict[str, Any]:
    """At most ``limit`` of the filtered shells for plots: all of them, or every k-th by id (a
    deterministic thinning, said in ``step``) when there are more; numeric metrics and design
    parameters, as columns."""
    conds, errors = _conditions(filters)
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


def list_runs(session: Session, limit: int = 20) -> dict[str, Any]:
    """The latest sweeps (with progress) and campaigns (with status), newest first."""
    from service.campaigns import campaign_status

    sweeps = session.scalars(select(Sweep.id).order_by(Sweep.id.desc()).limit(limit)).all()
    campaigns = session.scalars(select(Campaign.id).order_by(Campaign.id.desc()).limit(limit)).all()
    return {"sweeps": [sweep_progress(session, s) for s in sweeps],
            "campaigns": [campaign_status(session, c) for c in campaigns]}


def fields_info() -> dict[str, Any]:
    kinds = {k: ("flag" if v is bool else "int" if v is int else "float") for k, v in METRIC_COLUMNS.items()}
    return {"metrics": kinds, "parameters": sorted(NUMERIC_FIELDS)}


def pareto(session: Session, objectives: str, filters: dict[str, Any]) -> dict[str, Any]:
    """Non-dominated shells for 2 or 3 ``metric:max|min`` objectives among the filtered catalog."""
    from core.pareto import pareto_front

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
    conds, bad = _conditions(filters)
    if bad:
        raise CatalogError(bad)
    cols = [getattr(Result, n) for n, _ in parsed]
    rows = session.execute(select(Result.id, *cols).where(*conds, *[c.is_not(None) for c in cols])
                           .order_by(Result.id)).all()
    import numpy as np

    values = np.array([r[1:] for r in rows], dtype=float).reshape(len(rows), len(parsed))
    items = [{"id": r[0], **{n: r[k + 1] for k, (n, _) in enumerate(parsed)}} for r in rows]
    keep = pareto_front(values, [up for _, up in parsed])
    return {"objectives": [{"metric": n, "sense": "max" if up else "min"} for n, up in parsed],
            "considered": len(items), "items": [items[k] for k in keep]}


def export_rows(session: Session, filters: dict[str, Any]) -> tuple[list[str], list[list[Any]]]:
    """Design Explorer CSV: ``in:`` columns for numeric design parameters, ``out:`` for metrics."""
    page = list_shells(session, filters=filters, sort="id", order="asc", limit=1_000_000, cursor=None, fields=None)
    params = sorted(NUMERIC_FIELDS)
    metrics = [m for m in METRIC_COLUMNS]
    header = ["id", *[f"in:{p}" for p in params], *[f"out:{m}" for m in metrics]]
    rows = [[i["id"], *[i["params"].get(p) for p in params], *[i[m] for m in metrics]] for i in page["items"]]
    return header, rows


def get_shell(session: Session, shell_id: int) -> dict[str, Any] | None:
    res = session.get(Result, shell_id)
    if res is None:
        return None
    design = session.get(DesignRow, res.design_id)
    form = unpack_form(res.form) if res.form else None
    return {"id": res.id, "design_id": res.design_id, "solver_version": res.solver_version,
            "design": design.params if design else None, "metrics": res.metrics, "form": form}


def health(session: Session) -> dict[str, Any]:
    queued = session.scalar(select(func.count()).select_from(Job).where(Job.status == JobStatus.QUEUED)) or 0
    running = session.scalar(select(func.count()).select_from(Job).where(Job.status == JobStatus.RUNNING)) or 0
    since = datetime.now(UTC) - timedelta(minutes=1)
    from service.models import Worker

    alive = time.time() - 60.0
    owners = session.scalars(select(Worker.owner).where(Worker.last_seen > alive, Worker.role == "worker")).all()
    drivers = session.scalar(select(func.count()).select_from(Worker).where(Worker.last_seen > alive,
                                                                            Worker.role == "driver")) or 0
    recent = session.scalar(select(func.count()).select_from(Job).where(Job.finished_at >= since)) or 0
    return {"database": "ok", "queue_depth": int(queued), "running": int(running),
            "workers_seen": len(owners), "drivers_seen": int(drivers), "jobs_finished_last_minute": int(recent)}
