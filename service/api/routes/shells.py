"""The catalog of form-found shells: filter, sort, page; one shell in full; service health."""

from __future__ import annotations

import csv
import io
from typing import Any, Literal

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import PlainTextResponse
from sqlalchemy import text

from service import catalog
from service.api.deps import ReadKey, SessionDep, unprocessable

router = APIRouter(tags=["shells"])


@router.get("/api/v1/shells", dependencies=[ReadKey],
            responses={422: {"description": "unknown filter, sort or cursor"}})
def list_shells(
    request: Request,
    session: SessionDep,
    sort: str = "id",
    order: Literal["asc", "desc"] = "asc",
    limit: int = Query(default=50, ge=1, le=1000),
    cursor: str | None = None,
    fields: str | None = Query(default=None, description="comma-separated metric names (and params)"),
) -> dict[str, Any]:
    """Filters: ``min_<metric>``/``max_<metric>`` on numeric metrics, ``<flag>=true|false`` on flags."""
    reserved = {"sort", "order", "limit", "cursor", "fields"}
    filters = {k: v for k, v in request.query_params.items() if k not in reserved}
    try:
        return catalog.list_shells(session, filters=filters, sort=sort, order=order, limit=limit, cursor=cursor,
                                   fields=[f for f in fields.split(",") if f] if fields else None)
    except catalog.CatalogError as exc:
        raise unprocessable(exc, "query") from None


def _filters(request: Request, reserved: set[str]) -> dict[str, str]:
    return {k: v for k, v in request.query_params.items() if k not in reserved}


@router.get("/api/v1/shells/pareto", dependencies=[ReadKey], responses={422: {"description": "bad objectives"}})
def pareto(request: Request, session: SessionDep,
           objectives: str = Query(description="2 or 3 of metric:max|min, comma-separated")) -> dict[str, Any]:
    """The non-dominated shells for the objectives, among the shells the other filters select."""
    try:
        return catalog.pareto(session, objectives, _filters(request, {"objectives"}))
    except catalog.CatalogError as exc:
        raise unprocessable(exc, "query") from None


@router.get("/api/v1/shells/export.csv", dependencies=[ReadKey], response_class=PlainTextResponse,
            responses={200: {"content": {"text/csv": {}}}, 422: {"description": "unknown filter"}})
def export_csv(request: Request, session: SessionDep) -> PlainTextResponse:
    """The (filtered) catalog in Design Explorer's CSV format (``in:`` and ``out:`` columns)."""
    try:
        header, rows = catalog.export_rows(session, _filters(request, set()))
    except catalog.CatalogError as exc:
        raise unprocessable(exc, "query") from None
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows(rows)
    return PlainTextResponse(buf.getvalue(), media_type="text/csv")


@router.get("/api/v1/shells/{shell_id}", dependencies=[ReadKey], responses={404: {"description": "unknown shell"}})
def read_shell(shell_id: int, session: SessionDep) -> dict[str, Any]:
    shell = catalog.get_shell(session, shell_id)
    if shell is None:
        raise HTTPException(status_code=404, detail=f"no shell {shell_id}")
    return shell


@router.get("/health")
def health(session: SessionDep) -> dict[str, Any]:
    session.execute(text("SELECT 1"))
    return catalog.health(session)
