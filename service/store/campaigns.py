"""Campaigns in the catalog: submit (validated), status with history, cancel. No search here:
a driver (``workers/campaign.py``) runs it."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from core.explore.objective import CampaignSpec, objective_metrics
from core.versions import SOLVER_VERSION
from service.store.jobs import check_quota
from service.store.models import (
    METRIC_COLUMNS,
    Campaign,
    CampaignEvaluation,
    CampaignStatus,
    Design,
    EvaluationStatus,
    Job,
    JobStatus,
    Result,
)
from service.store.requests import CatalogError, check_owner, design_from_request

__all__ = ["campaign_status", "cancel_campaign", "history", "submit_campaign"]


def submit_campaign(session: Session, body: dict[str, Any], max_budget: int, key_id: int | None = None,
                    max_waiting: int | None = None) -> Campaign:
    """Validate and store a campaign (status queued) owned by ``key_id``; CatalogError names every bad field,
    QuotaExceeded when the key has ``max_waiting`` designs waiting or more than its parallelism allows."""
    try:
        spec = CampaignSpec.model_validate(body)
    except ValidationError as exc:
        errors = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"])
            msg = e["msg"].removeprefix("Value error, ")
            errors.append((loc or msg.split(":")[0], msg))
        raise CatalogError(errors) from None
    if spec.budget > max_budget:
        raise CatalogError([("budget", f"at most {max_budget} evaluations (KNITSHELL_MAX_CAMPAIGN_BUDGET)")])
    errors = metric_errors(spec)
    if errors:
        raise CatalogError(errors)
    design_from_request(spec.design, spec.preset, spec.overrides)  # CatalogError names the field
    if max_waiting is not None:  # its evaluations are queued a parallelism at a time, each the key's
        check_quota(session, key_id, spec.parallelism, max_waiting)
    row = Campaign(spec=spec.model_dump(mode="json"), status=CampaignStatus.QUEUED, evaluations=0, key_id=key_id)
    session.add(row)
    session.flush()
    return row


def metric_errors(spec: CampaignSpec) -> list[tuple[str, str]]:
    """The objective's and the constraints' metrics checked against the catalog's metrics and their
    types at submit time, so a campaign never burns its budget on a metric no evaluation has."""
    known = ", ".join(sorted(METRIC_COLUMNS))
    errors: list[tuple[str, str]] = []
    for name in objective_metrics(spec.objective):
        kind = METRIC_COLUMNS.get(name)
        if kind is None:
            errors.append(("objective", f"unknown metric {str(name)[:60]!r}; metrics: {known}"))
        elif kind is str:
            errors.append(("objective", f"{name} is text: an objective needs a number"))
    for name, rule in spec.constraints.items():
        where = f"constraints.{str(name)[:60]}"
        kind = METRIC_COLUMNS.get(name)
        if kind is None:
            errors.append((where, f"unknown metric; metrics: {known}"))
            continue
        if isinstance(rule, bool):
            if kind is not bool:
                errors.append((where, f"true or false constrains a yes/no metric; {name} is a {kind.__name__}"))
            continue
        op, value = rule
        if op == "in":
            ok = kind is str
        elif kind is bool:
            ok = isinstance(value, bool) and op == "=="
        elif kind is str:
            ok = isinstance(value, str) and op == "=="
        else:
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value) \
                and abs(value) <= 1e300
        if not ok:
            want = {bool: '["==", true|false]', str: '["==", TEXT] or ["in", [TEXT, ...]]'}.get(
                kind, '[">=" | "<=" | "==", NUMBER]')
            errors.append((where, f"{name} takes {want}, got {rule!r}"[:300]))
    return errors


def history(session: Session, campaign_id: int) -> list[dict[str, Any]]:
    rows = session.execute(select(CampaignEvaluation).where(CampaignEvaluation.campaign_id == campaign_id)
                           .order_by(CampaignEvaluation.seq)).scalars().all()
    return [{"seq": r.seq, "value": r.value, "objective": r.raw, "status": r.status, "design_id": r.design_id,
             "point": r.point} for r in rows if r.status != EvaluationStatus.PENDING]


def campaign_status(session: Session, campaign_id: int, *, with_history: bool = True) -> dict[str, Any] | None:
    row = session.get(Campaign, campaign_id)
    if row is None:
        return None
    spec = row.spec
    past = history(session, campaign_id)
    best: dict[str, Any] | None = None
    if row.best_design_id is not None:
        design = session.get(Design, row.best_design_id)
        result = session.scalar(select(Result).where(Result.design_id == row.best_design_id,
                                                     Result.solver_version == SOLVER_VERSION))
        metrics = result.metrics if result else None
        if metrics is None and design is not None:  # a fabrication-only campaign stores no shells
            metrics = _fabrication_metrics(design.params)
        best = {"design_id": row.best_design_id, "shell_id": result.id if result else None,
                "design": design.params if design else None, "metrics": metrics,
                "point": next((h["point"] for h in past if h["design_id"] == row.best_design_id), None)}
    out = {"id": row.id, "status": row.status, "method": spec.get("method"), "objective": spec.get("objective"),
           "budget": spec.get("budget"), "evaluations": row.evaluations, "best_value": row.best_value,
           "best_objective": _shown(spec.get("objective"), past, row.best_design_id, row.best_value),
           "best": best, "message": row.message,
           "created_at": row.created_at.isoformat() if row.created_at else None,
           "finished_at": row.finished_at.isoformat() if row.finished_at else None,
           "links": {"history_png": f"/api/v1/campaigns/{row.id}/history.png",
                     "best_shell": f"/api/v1/shells/{best['shell_id']}" if best and best["shell_id"] else None}}
    if with_history:
        out["history"] = [h["value"] for h in past]
        out["history_penalized"] = [h["objective"] is None or h["value"] != h["objective"] for h in past]
    return out


def _shown(objective: Any, past: list[dict[str, Any]], design_id: int | None,
           value: float | None) -> dict[str, Any] | None:
    """The best evaluation's objective as asked for (its raw value, without penalties), and whether its searched
    value carries a penalty (a broken constraint)."""
    from core.explore.objective import as_shown

    best = next((h for h in past if h["design_id"] == design_id and h["value"] == value), None)
    shown = as_shown(objective, best["objective"] if best else None)
    if shown is None or best is None:
        return None
    return {"label": shown[0], "value": shown[1], "penalized": best["value"] != best["objective"]}


def _fabrication_metrics(params: dict[str, Any]) -> dict[str, Any] | None:
    from core.shell.design import Design as DesignModel
    from core.shell.evaluation import Compute, evaluate

    try:
        return dict(evaluate(DesignModel.model_validate(params), compute=Compute.FABRICATION).metrics)
    except (ValidationError, ValueError):
        return None


def cancel_campaign(session: Session, campaign_id: int, key_id: int | None = None, scope: str = "admin") -> bool:
    """Cancel a campaign (its queued evaluations too); False when there is none. NotOwner when ``key_id`` (of
    ``scope``) is not its owner's and not an admin key: no key cancels another's work."""
    row = session.get(Campaign, campaign_id)
    if row is None:
        return False
    check_owner("campaign", campaign_id, row.key_id, key_id, scope)
    if row.status in (CampaignStatus.QUEUED, CampaignStatus.RUNNING):
        row.status, row.message, row.finished_at = CampaignStatus.CANCELLED, "cancelled by request", datetime.now(UTC)
        session.execute(update(Job).where(Job.campaign_id == campaign_id, Job.status == JobStatus.QUEUED)
                        .values(status=JobStatus.CANCELLED, finished_at=datetime.now(UTC)))
    return True
