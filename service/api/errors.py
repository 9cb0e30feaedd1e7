"""Every error the API answers, in one shape and one place: RFC 9457 problem details
(``application/problem+json``).

A problem is ``{"type", "title", "status", "detail", "instance"}``: ``detail`` is always one sentence a
person can read, and a request whose fields are wrong keeps FastAPI's field list under ``errors`` (each
entry ``{"loc", "msg", "type"}``, ``loc`` under the query for a read and under the body for a write). A
``type`` is ``about:blank`` when the status says it all (RFC 9457 4.2.1: the title is then the status'
phrase), or one of :data:`TYPES`, a relative URI the server documents at ``/problems/{name}``.

Handled here: FastAPI's validation errors, every ``HTTPException`` (routing's 404 and 405 too), the store's
``CatalogError`` (422; ``QuotaExceeded`` 429 with Retry-After; ``NotOwner`` 403), the database being
unavailable or the pool exhausted (503 with Retry-After), and any other failure (500, the trace to the log).
The door (:mod:`service.api.guard`) answers its refusals with :func:`problem` too."""

from __future__ import annotations

import logging
import re
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from sqlalchemy.exc import TimeoutError as PoolTimeout
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.store.db import error_text
from service.store.requests import CatalogError, NotOwner, QuotaExceeded

__all__ = ["MEDIA_TYPE", "TYPES", "ProblemError", "install", "problem", "unprocessable"]

log = logging.getLogger("knitshell.api")

MEDIA_TYPE = "application/problem+json"
RETRY_AFTER_QUOTA = "60"
"""Seconds a client waits before asking again past its quota."""

TYPES: dict[str, tuple[str, str]] = {
    "invalid-input": ("Invalid input", "One or more fields of the request are out of their limits or of the wrong "
                                       "kind. Each is listed under errors with its location (query, path or body, "
                                       "then the field) and the limit it broke; nothing was stored."),
    "quota-exceeded": ("Quota exceeded", "The key has as much work waiting as it may (designs, campaign evaluations "
                                         "or exports queued or running). Retry after the Retry-After seconds, once "
                                         "some of it is done or cancelled."),
    "not-owner": ("Not the owner", "The work belongs to another key: only its owner or an admin key may change it."),
    "database-unavailable": ("Database unavailable", "The catalog's database did not answer in time (locked, "
                                                     "restarting or out of connections). Nothing was written; retry "
                                                     "after the Retry-After seconds."),
    "not-exported": ("Not exported yet", "The shell has no export with these options cached or under way. GET never "
                                         "starts work: POST /api/v1/shells/{id}/exports with the options queues it "
                                         "(202 and a Location to poll), then this URL answers with the file."),
}
"""The problem types the API names, by their name under ``/problems/``: a title and what a client does."""


class ProblemError(HTTPException):
    """An HTTPException that names its problem type (one of :data:`TYPES`)."""

    def __init__(self, status_code: int, detail: str, kind: str, headers: dict[str, str] | None = None) -> None:
        assert kind in TYPES, kind
        super().__init__(status_code=status_code, detail=detail, headers=headers)
        self.kind = kind


def problem(status: int, detail: str, *, kind: str | None = None, instance: str | None = None,
            errors: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """A problem details object: ``kind`` one of :data:`TYPES` (else ``about:blank``, titled by the status)."""
    body: dict[str, Any] = {"type": f"/problems/{kind}" if kind else "about:blank",
                            "title": TYPES[kind][0] if kind else HTTPStatus(status).phrase,
                            "status": status, "detail": detail}
    if instance is not None:
        body["instance"] = instance
    if errors is not None:
        body["errors"] = errors
    return body


def _field_summary(errors: list[dict[str, Any]]) -> str:
    """One sentence naming the wrong fields (the list itself is under ``errors``)."""
    parts = [f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors[:5]]
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    noun = "field is" if len(errors) == 1 else "fields are"
    return f"{len(errors)} {noun} invalid: " + "; ".join(parts) + more


def _answer(request: Request, status: int, detail: str, *, kind: str | None = None,
            errors: list[dict[str, Any]] | None = None, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(problem(status, detail, kind=kind, instance=request.url.path, errors=errors),
                        status_code=status, headers=headers, media_type=MEDIA_TYPE)


def _details(exc: CatalogError, where: str, kind: str) -> list[dict[str, Any]]:
    def loc(text: str) -> list[str]:
        return [where, *(text.split(".") if re.fullmatch(r"[\w.]+", text) else [text])]

    return [{"loc": loc(field), "msg": msg, "type": kind} for field, msg in exc.errors]


def unprocessable(exc: CatalogError, where: str) -> HTTPException:
    """A 422 naming each offending field, ``where`` is body or query (for the few routes that name the place
    themselves)."""
    return HTTPException(status_code=422, detail=_details(exc, where, "value_error"))


async def _catalog_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, CatalogError)
    if isinstance(exc, NotOwner):
        errors = _details(exc, "path", "not_owner")
        return _answer(request, 403, "; ".join(m for _, m in exc.errors), kind="not-owner", errors=errors)
    if isinstance(exc, QuotaExceeded):
        errors = _details(exc, "body", "quota")
        return _answer(request, 429, "; ".join(m for _, m in exc.errors), kind="quota-exceeded", errors=errors,
                       headers={"Retry-After": RETRY_AFTER_QUOTA})
    where = "query" if request.method in ("GET", "HEAD", "DELETE") else "body"
    errors = _details(exc, where, "value_error")
    return _answer(request, 422, _field_summary(errors), kind="invalid-input", errors=errors)


async def _validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [{"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"]} for e in exc.errors()]
    return _answer(request, 422, _field_summary(errors), kind="invalid-input", errors=jsonable_encoder(errors))


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    headers = dict(exc.headers or {})
    if isinstance(exc.detail, list):  # a field list (errors.unprocessable)
        errors = jsonable_encoder(exc.detail)
        return _answer(request, exc.status_code, _field_summary(errors), kind="invalid-input", errors=errors,
                       headers=headers)
    detail = exc.detail if isinstance(exc.detail, str) and exc.detail else HTTPStatus(exc.status_code).phrase
    return _answer(request, exc.status_code, detail, kind=getattr(exc, "kind", None), headers=headers)


async def _database_unavailable(request: Request, exc: Exception) -> JSONResponse:
    """The database did not answer (locked past the busy timeout, restarting, out of connections), or every
    connection of the server's pool was taken past its timeout: 503 with Retry-After, the connection kept;
    nothing was written (the transaction rolled back)."""
    why = error_text(exc)
    log.warning("%s %s: database unavailable: %s", request.method, request.url.path, why)
    return _answer(request, 503, f"database unavailable, try again: {why}", kind="database-unavailable",
                   headers={"Retry-After": "2"})


async def _server_error(request: Request, exc: Exception) -> JSONResponse:
    """Any other failure: a 500 naming the error's type (the trace goes to the log)."""
    from service.api.guard import SECURITY_HEADERS

    log.exception("%s %s failed", request.method, request.url.path, exc_info=exc)
    # this handler answers outside the Guard middleware: the security headers are added here
    return _answer(request, 500, f"internal error ({type(exc).__name__})",
                   headers={k.decode(): v.decode() for k, v in SECURITY_HEADERS})


def document(schema: dict[str, Any]) -> dict[str, Any]:
    """The OpenAPI document with every error response (4xx, 5xx) described as a problem: FastAPI's own 422
    schema (``HTTPValidationError``) replaced by ``Problem``."""
    from service.api.schemas import Problem

    components = schema.setdefault("components", {}).setdefault("schemas", {})
    problem_schema = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    for name, sub in problem_schema.pop("$defs", {}).items():
        components[name] = sub
    components["Problem"] = problem_schema
    content = {MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            for code, response in operation.get("responses", {}).items():
                if code[0] in "45":
                    response["content"] = content
                    if code == "422":
                        response["description"] = "invalid input: each field and its limit under errors"
    for unused in ("HTTPValidationError", "ValidationError"):
        components.pop(unused, None)
    return schema


def install(app: FastAPI) -> None:
    from fastapi.openapi.utils import get_openapi

    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(CatalogError, _catalog_error)
    app.add_exception_handler(OperationalError, _database_unavailable)
    app.add_exception_handler(PoolTimeout, _database_unavailable)
    app.add_exception_handler(Exception, _server_error)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = document(get_openapi(title=app.title, version=app.version, routes=app.routes,
                                                      description=app.description))
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
