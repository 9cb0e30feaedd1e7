"""Knit exports as queued work: ask (202 and the export's status), poll its progress, download its
file, cached per shell, options and solver version. Workers compute them (``workers.exports``)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import JSONResponse, Response, StreamingResponse
from starlette.background import BackgroundTask

from service import store
from service.api.deps import (
    CostlyKey,
    ExportKey,
    RowId,
    SessionDep,
    SettingsDep,
    charge,
    download_slot,
    export_slot,
    exporter,
    writing,
)
from service.api.errors import ProblemError, unprocessable
from service.api.schemas import ExportIn, ExportOut, Format, Validate
from service.store import exports
from service.store.models import ExportStatus

router = APIRouter(prefix="/api/v1", tags=["exports"])
ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"description": "no key"}, 404: {"description": "unknown shell or export"},
    409: {"description": "the export failed (the shell cannot be knitted on its machine profile, ...)"},
    422: {"description": "unknown format or section"},
    429: {"description": "the key has max_exports_per_key exports queued or running (Retry-After)"},
    503: {"description": "the database is busy, or every download slot (Retry-After)"}}


KNIT_FORMATS = frozenset({"zip", "knitout", "stitchmap", "manifest", "dat"})
"""The formats made from the knit plan: a shell the catalog knows is not fabricable has none."""


def _options(session: SessionDep, shell_id: int, body: ExportIn) -> exports.ExportOptions:
    """The checked options of an export of a stored shell: 404 for an unknown shell, 422 for an
    unknown section (named with the shell's sections)."""
    from core.knit.plan import section_names
    from core.shell.pattern import strut_pattern

    params = exports.design_of_shell(session, shell_id)
    if params is None:
        raise HTTPException(status_code=404, detail=f"no shell {shell_id}")
    if body.format in KNIT_FORMATS:
        why = exports.unknittable(session, shell_id)
        if why is not None:  # refused at the door, not queued to fail in a worker
            raise HTTPException(status_code=409, detail=f"shell {shell_id} cannot be knitted: " + "; ".join(why))
    if body.membrane_resolution is not None:
        try:
            store.design_from_request({**params, "membrane_resolution": body.membrane_resolution}, None, None)
        except store.CatalogError as exc:
            raise unprocessable(store.CatalogError([
                ("membrane_resolution", msg) for _, msg in exc.errors]), "body") from None
    if body.section is not None:
        design = store.design_from_request(params, None, None)
        names = section_names(strut_pattern(design), design)
        if body.section not in names:
            raise unprocessable(store.CatalogError([("section", f"no section {body.section!r}; this shell's "
                                                                f"sections: {', '.join(names)}")]), "query")
    return exports.ExportOptions(format=body.format, section=body.section, validate=body.validate_knitout,
                                 dat=body.dat, membrane_resolution=body.membrane_resolution).canonical(params)


def _queued(row: Any) -> JSONResponse:
    """202 with the export's status and its Location (200 once it is done or failed)."""
    view = exports.export_view(row)
    code = 202 if row.status in (ExportStatus.QUEUED, ExportStatus.RUNNING) else 200
    return JSONResponse(ExportOut(**view).model_dump(), status_code=code,
                        headers={"Location": f"/api/v1/exports/{row.id}", "Retry-After": "2"})


@router.post("/shells/{shell_id}/exports", response_model=ExportOut, status_code=202, dependencies=[CostlyKey],
             responses={200: {"description": "already done (or failed): the cached export"}, **ERRORS})
def request_export(shell_id: RowId, body: ExportIn, session: SessionDep, request: Request,
                   settings: SettingsDep) -> JSONResponse:
    """Queue a knit export of a stored shell (or find the same one cached or under way): 202 with
    its status and Location; poll that, then download the file. Options are canonicalized (the
    resolution snapped to the model's levels, options a format ignores dropped): the answer's
    ``options`` are what is computed. A key may have ``max_exports_per_key`` exports queued or
    running (429 with Retry-After past it)."""
    options = _options(session, shell_id, body)
    cached = exports.find_export(session, shell_id, options)
    if cached is not None and cached.status in (ExportStatus.DONE, ExportStatus.FAILED):
        return _queued(cached)  # a read: the cached outcome (downloading it marks it used)
    with writing(session):
        row = exports.request_export(session, shell_id, options, request.state.key_id, settings.max_exports_per_key)
    return _queued(row)


@router.post("/exports/{export_id}/retry", response_model=ExportOut, status_code=202, dependencies=[ExportKey],
             responses={403: {"description": "another key's export"}, **ERRORS})
def retry_export(export_id: RowId, session: SessionDep, request: Request) -> JSONResponse:
    """Queue a failed or cancelled export again from its first attempt (an export lost to dying workers, or
    one whose cause was mended): its owner or an admin key only. Another state is answered as it is."""
    from service.store.requests import check_owner

    with writing(session):
        row = exports.get_export(session, export_id)
        if row is None:
            raise HTTPException(status_code=404, detail=f"no export {export_id}")
        check_owner("export", export_id, row.key_id, request.state.key_id, request.state.key_scope or "read",
                    "retry")
        row = exports.retry_export(session, export_id)
    return _queued(row)


@router.get("/exports/{export_id}", response_model=ExportOut, dependencies=[ExportKey], responses=ERRORS)
def export_status(export_id: RowId, session: SessionDep, settings: SettingsDep) -> dict[str, Any]:
    """An export's state, progress and stage; asking keeps it wanted (one not asked about for
    ``export_abandon_seconds`` is cancelled)."""
    # a write every few seconds: it keeps the export wanted
    row = exports.get_export(session, export_id, touch=True, abandon_seconds=settings.export_abandon_seconds)
    session.commit()
    if row is None:
        raise HTTPException(status_code=404, detail=f"no export {export_id}")
    return exports.export_view(row)


@router.get("/exports/{export_id}/download", dependencies=[CostlyKey],
            responses={200: {"content": {"application/zip": {}, "text/plain": {}, "image/png": {},
                                         "application/json": {}, "model/gltf-binary": {}}}, **ERRORS})
def download_export(export_id: RowId, session: SessionDep, request: Request) -> Response:
    """A done export's file, streamed from the catalog a piece at a time; 409 with its status while it is
    not done; 503 with Retry-After when every download slot is busy."""
    with writing(session):
        row = exports.open_export(session, export_id)
    if row is None:
        found = exports.get_export(session, export_id)
        if found is None:
            raise HTTPException(status_code=404, detail=f"no export {export_id}")
        raise HTTPException(status_code=409, detail=f"export {export_id} is {found.status}, not done"
                                                    + (f": {found.error}" if found.error else ""))
    return _stream(request, session, row)


def _stream(request: Request, session: SessionDep, row: Any) -> Response:
    """A done export's file as a stream (one download slot held until it ends, no connection held between its
    pieces, one piece in memory)."""
    slot = download_slot(request)
    ident, size = int(row.id), int(row.size or 0)
    headers = {"Content-Disposition": f'attachment; filename="{row.filename or "export"}"',
               "X-Knitout-Check": row.check or "not run", "Content-Length": str(size)}
    media = row.media_type or "application/octet-stream"
    session.close()
    engine = request.app.state.engine

    def pieces() -> Iterator[bytes]:
        try:
            yield from exports.export_chunks(engine, ident, size)
        finally:
            slot.release()

    return StreamingResponse(pieces(), media_type=media, headers=headers, background=BackgroundTask(slot.release))


def _file(filename: str, media_type: str, content: bytes, check: str | None) -> Response:
    return Response(content, media_type=media_type,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"',
                             "X-Knitout-Check": check or "not run"})


@router.get("/shells/{shell_id}/export",
            responses={200: {"content": {"application/zip": {}, "text/plain": {}, "image/png": {},
                                         "application/json": {}, "model/gltf-binary": {}}},
                       202: {"description": "queued or under way: the export's status (poll its Location)"},
                       **ERRORS, 404: {"description": "unknown shell, or no such export cached or under way "
                                                      "(POST /shells/{id}/exports queues it)"}})
def export_shell(
    shell_id: RowId, session: SessionDep, request: Request, settings: SettingsDep,
    format: Format = "zip",
    section: str | None = Query(default=None, max_length=100, description="one section (knitout, stitchmap)"),
    validate: Validate = Query(default="auto", description="run the knitout on knitout-interpreter; auto: when "
                                                           "small enough"),
    dat: bool = Query(default=False, description="add Shima DAT files to the zip (about a minute a small section)"),
) -> Response:
    """The shell's export, one URL to read: the file when it is cached (200); a 202 with its status and
    Location to poll while it is queued or under way; a 409 with its reason when it failed; a 404
    (problem type ``not-exported``) when nobody asked for it. A GET never queues work:
    ``POST /shells/{id}/exports`` does. One section's stitch map (the dashboard's picture) is the
    exception, computed in the request and cached, under one of the server's ``max_concurrent_exports``
    slots (503 with Retry-After when all are busy), and needs no key; every other format needs one
    (``exports_need_key``)."""
    picture = format == "stitchmap" and section is not None
    if not picture:
        exporter(request, session, settings, request.headers.get("x-api-key"))
    charge(request, getattr(request.state, "key_id", None))
    options = _options(session, shell_id, ExportIn(format=format, section=section, validate=validate, dat=dat))
    row = exports.find_export(session, shell_id, options)
    if row is not None and row.status == ExportStatus.DONE:
        with writing(session):
            opened = exports.open_export(session, row.id)
        if opened is not None:
            return _stream(request, session, opened)
    if row is not None and row.status == ExportStatus.FAILED:
        raise HTTPException(status_code=409, detail=row.error or "the export failed")
    if picture:
        return _picture(session, request, settings, shell_id, options)
    if row is not None and row.status in (ExportStatus.QUEUED, ExportStatus.RUNNING):
        return _queued(row)
    body = {k: v for k, v in {"format": options.format, "section": options.section,
                              "validate": validate if validate != "auto" else None,
                              "dat": dat or None}.items() if v is not None}
    raise ProblemError(404, f"shell {shell_id} has no {options.format} export with these options cached or under "
                            f"way: POST /api/v1/shells/{shell_id}/exports with {json.dumps(body)} queues it",
                       "not-exported")


def _picture(session: SessionDep, request: Request, settings: SettingsDep, shell_id: int,
             options: exports.ExportOptions) -> Response:
    """One section's stitch map, computed here (about 0.2 to 1.5 s) and cached, a failure too (asked again it
    is a 409 from the row, not the same CPU)."""
    from core.knit.plan import KnitPlanError
    from service.export.bundle import export_shell as run_export
    from service.export.bundle import package

    params = exports.design_of_shell(session, shell_id)
    assert params is not None
    design = store.design_from_request(params, None, None)
    session.close()  # the database connection goes back to the pool before the CPU work
    try:
        with export_slot(request):
            pkg = package(run_export(design, {"stitchmap"}, sections={options.section} if options.section else None,
                                     validate=False, name=f"shell-{shell_id}"), "stitchmap", f"shell-{shell_id}")
    except KnitPlanError as exc:
        with writing(session):
            exports.store_failure(session, shell_id, options, str(exc))
        raise HTTPException(status_code=409, detail=str(exc)) from None
    with writing(session):
        exports.store_export(session, shell_id, options, pkg.filename, pkg.media_type, pkg.content, pkg.check,
                             settings.export_cache_bytes)
    return _file(pkg.filename, pkg.media_type, pkg.content, pkg.check)
