"""How the store's request errors become HTTP answers, in one place: a CatalogError (bad content,
naming each field and its limit) is a 422 in FastAPI's error shape, with ``loc`` under the query for a
read and under the body for a write; a QuotaExceeded (a CatalogError too) is a 429 with Retry-After."""

from __future__ import annotations

import re

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import JSONResponse

from service.store.jobs import QuotaExceeded
from service.store.requests import CatalogError, NotOwner

__all__ = ["install", "unprocessable"]

RETRY_AFTER_QUOTA = "60"
"""Seconds a client waits before asking again past its quota."""


def _details(exc: CatalogError, where: str, kind: str) -> list[dict[str, object]]:
    def loc(text: str) -> list[str]:
        return [where, *(text.split(".") if re.fullmatch(r"[\w.]+", text) else [text])]

    return [{"loc": loc(field), "msg": msg, "type": kind} for field, msg in exc.errors]


def unprocessable(exc: CatalogError, where: str) -> HTTPException:
    """422 in FastAPI's error shape: one entry per offending field, ``where`` is body or query (for the
    few routes that name the place themselves)."""
    return HTTPException(status_code=422, detail=_details(exc, where, "value_error"))


async def _catalog_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, CatalogError)
    if isinstance(exc, NotOwner):
        return JSONResponse(status_code=403, content={"detail": _details(exc, "path", "not_owner")})
    if isinstance(exc, QuotaExceeded):
        return JSONResponse(status_code=429, content={"detail": _details(exc, "body", "quota")},
                            headers={"Retry-After": RETRY_AFTER_QUOTA})
    where = "query" if request.method in ("GET", "HEAD", "DELETE") else "body"
    return JSONResponse(status_code=422, content={"detail": _details(exc, where, "value_error")})


def install(app: FastAPI) -> None:
    app.add_exception_handler(CatalogError, _catalog_error)
