"""Optimization campaigns: queue (202 + Location), status with history, convergence plot, cancel."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response

from core.explore.objective import CampaignSpec
from service.api.deps import ReadKey, RowId, SessionDep, SettingsDep, WriteKey, writing
from service.api.routes.jobs import ERRORS, LOCATION
from service.api.schemas import CampaignOut
from service.store import campaigns

router = APIRouter(prefix="/api/v1", tags=["campaigns"])


@router.post("/campaigns", response_model=CampaignOut, status_code=202, dependencies=[WriteKey],
             responses={202: {"headers": LOCATION}, **ERRORS})
def create_campaign(body: CampaignSpec, session: SessionDep, settings: SettingsDep,
                    response: Response, request: Request) -> dict[str, Any]:
    """A campaign: base design, variables, objective, constraints, budget, seed, parallelism,
    method. A campaign driver (``knitshell driver``, started by ``knitshell run``) runs it. It is the key's:
    its evaluations count against the key's waiting quota, and only the key (or an admin key) may cancel it."""
    with writing(session):
        row = campaigns.submit_campaign(session, body.model_dump(mode="json"), settings.max_campaign_budget,
                                        request.state.key_id, settings.max_waiting_per_key)
    response.headers["Location"] = f"/api/v1/campaigns/{row.id}"
    return campaigns.campaign_status(session, row.id) or {}


@router.get("/campaigns/{campaign_id}", response_model=CampaignOut,
            dependencies=[ReadKey], responses={404: {"description": "unknown campaign"}})
def read_campaign(campaign_id: RowId, session: SessionDep) -> dict[str, Any]:
    status = campaigns.campaign_status(session, campaign_id)
    if status is None:
        raise HTTPException(status_code=404, detail=f"no campaign {campaign_id}")
    return status


@router.get("/campaigns/{campaign_id}/history.png", dependencies=[ReadKey],
            responses={200: {"content": {"image/png": {}}}, 404: {"description": "unknown campaign"}})
def campaign_history_png(campaign_id: RowId, session: SessionDep) -> Response:
    from core.explore.objective import objective_label
    from core.explore.plots import convergence_png

    status = campaigns.campaign_status(session, campaign_id)
    if status is None:
        raise HTTPException(status_code=404, detail=f"no campaign {campaign_id}")
    title = f"campaign {campaign_id} ({status['method']}): {status['evaluations']} of {status['budget']} evaluations"
    label, maximized = objective_label(status["objective"])
    name = status["method"] or "search"
    png = convergence_png({name: status["history"]}, title=title, penalized={name: status["history_penalized"]},
                          flip=maximized, ylabel=label)
    return Response(png, media_type="image/png")


@router.delete("/campaigns/{campaign_id}", response_model=CampaignOut, response_model_exclude_unset=True,
               dependencies=[WriteKey], responses={403: {"description": "another key's"},
                                                   404: {"description": "unknown"}})
def delete_campaign(campaign_id: RowId, session: SessionDep, request: Request) -> dict[str, Any]:
    """Cancel: the driver stops at its next evaluation; queued evaluations are cancelled. Only the key that
    queued it, or an admin key (403 otherwise)."""
    with writing(session):
        if not campaigns.cancel_campaign(session, campaign_id, request.state.key_id, request.state.key_scope):
            raise HTTPException(status_code=404, detail=f"no campaign {campaign_id}")
    return campaigns.campaign_status(session, campaign_id, with_history=False) or {}
