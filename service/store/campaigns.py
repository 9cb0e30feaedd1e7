"""Campaigns in the catalog: submit (validated), status with history, cancel. No search here:
a driver (``workers/campaign.py``) runs it."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from core.engine.solver import SOLVER_VERSION
from core.explore.objective import CampaignSpec
from service.store.models import (
    Campaign,
    CampaignEvaluation,
    CampaignStatus,
    Design,
    EvaluationStatus,
    Job,
    JobStatus,
    Result,
)
from service.store.requests import CatalogError, design_from_request

__all__ = ["campaign_status", "cancel_campaign", "history", "submit_campaign"]


def submit_campaign(session: Session, body: dict[str, Any], max_budget: int) -> Campaign:
    """Validate and store a campaign (status queued); CatalogError names every bad field."""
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
    design_from_request(spec.design, spec.preset, spec.overrides)  # CatalogError names the field
    row = Campaign(spec=spec.model_dump(mode="json"), status=CampaignStatus.QUEUED, evaluations=0)
    session.add(row)
    session.flush()
    return row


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
           "best": best, "message": row.message,
           "created_at": row.created_at.isoformat() if row.created_at else None,
           "finished_at": row.finished_at.isoformat() if row.finished_at else None,
           "links": {"history_png": f"/api/v1/campaigns/{row.id}/history.png",
                     "best_shell": f"/api/v1/shells/{best['shell_id']}" if best and best["shell_id"] else None}}
    if with_history:
        out["history"] = [h["value"] for h in past]
    return out


def _fabrication_metrics(params: dict[str, Any]) -> dict[str, Any] | None:
    from core.shell.design import Design as DesignModel
    from core.shell.evaluation import Compute, evaluate

    try:
        return evaluate(DesignModel.model_validate(params), compute=Compute.FABRICATION).metrics
    except (ValidationError, ValueError):
        return None


def cancel_campaign(session: Session, campaign_id: int) -> bool:
    row = session.get(Campaign, campaign_id)
    if row is None:
        return False
    if row.status in (CampaignStatus.QUEUED, CampaignStatus.RUNNING):
        row.status, row.message, row.finished_at = CampaignStatus.CANCELLED, "cancelled by request", datetime.now(UTC)
        session.execute(update(Job).where(Job.campaign_id == campaign_id, Job.status == JobStatus.QUEUED)
                        .values(status=JobStatus.CANCELLED, finished_at=datetime.now(UTC)))
    return True
