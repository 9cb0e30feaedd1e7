"""The catalog of form-found shells: filter, sort, page; one shell in full; service health."""

from __future__ import annotations

import csv
import io
import tempfile
from collections.abc import Iterator
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Header, HTTPException, Query, Request
from fastapi.responses import Response, StreamingResponse
from sqlalchemy import text
from sqlalchemy.exc import OperationalError
from starlette.background import BackgroundTask

from service import store
from service.api.deps import (
    CostlyKey,
    ReadKey,
    RowId,
    SessionDep,
    download_slot,
    export_slot,
)
from service.api.schemas import FieldsOut, GeometryOut, HealthOut, ParetoOut, RunsOut, SampleOut, ShellOut, ShellPage
from service.store.db import error_text

router = APIRouter(tags=["shells"])


@router.get("/api/v1/shells", response_model=ShellPage, response_model_exclude_unset=True, dependencies=[ReadKey],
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
    return store.list_shells(session, filters=filters, sort=sort, order=order, limit=limit, cursor=cursor,
                             fields=[f for f in fields.split(",") if f] if fields else None)


def _filters(request: Request, reserved: set[str]) -> dict[str, str]:
    return {k: v for k, v in request.query_params.items() if k not in reserved}


@router.get("/api/v1/shells/pareto", response_model=ParetoOut,
            dependencies=[ReadKey], responses={422: {"description": "bad objectives"}})
def pareto(request: Request, session: SessionDep,
           objectives: str = Query(description="2 or 3 of metric:max|min, comma-separated")) -> dict[str, Any]:
    """The non-dominated shells for the objectives, among the shells the other filters select."""
    return store.pareto(session, objectives, _filters(request, {"objectives"}))


@router.get("/api/v1/shells/export.csv", dependencies=[CostlyKey], response_class=StreamingResponse,
            responses={200: {"content": {"text/csv": {}}}, 401: {"description": "no key"},
                       422: {"description": "unknown filter"}})
def export_csv(request: Request, session: SessionDep,
               columns: Literal["varying", "all"] = Query(
                   default="varying", description="varying: only the parameters and metrics that differ between "
                                                  "the selected shells; all: every one")) -> StreamingResponse:
    """The (filtered) catalog in Design Explorer's CSV format: ``in:`` columns for the design parameters,
    ``out:`` for the metrics, ``img`` each shell's thumbnail URL; by default only the columns that vary.
    Streamed in batches: constant memory whatever the catalog's size. It holds one of the server's
    download slots while it streams (503 with Retry-After when all are busy)."""
    image = str(request.base_url).rstrip("/") + "/api/v1/shells/{id}/thumbnail.svg"
    header, batches = store.catalog_rows(request.app.state.engine, _filters(request, {"columns"}),
                                         varying=columns == "varying", image_url=image)
    session.close()
    slot = download_slot(request)

    def lines() -> Iterator[str]:
        try:
            buf = io.StringIO()
            writer = csv.writer(buf)
            writer.writerow(header)
            for rows in batches:
                writer.writerows(rows)
                yield buf.getvalue()
                buf.seek(0)
                buf.truncate()
            yield buf.getvalue()
        finally:
            slot.release()

    return StreamingResponse(lines(), media_type="text/csv", background=BackgroundTask(slot.release),
                             headers={"Content-Disposition": 'attachment; filename="catalog.csv"'})


@router.get("/api/v1/shells/export.parquet", dependencies=[CostlyKey],
            responses={200: {"content": {"application/vnd.apache.parquet": {}}}, 401: {"description": "no key"},
                       422: {"description": "unknown filter"}, 503: {"description": "every export slot busy"}})
def export_parquet(request: Request, session: SessionDep) -> Response:
    """The (filtered) catalog as Parquet for analysis: id, every numeric design parameter and every
    metric column, one row per shell (typed columns; pandas, polars, DuckDB read it), written one
    row group a batch to a spooled file (memory bounded), then streamed."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    header, batches = store.catalog_rows(request.app.state.engine, _filters(request, set()), varying=False)
    session.close()
    names = [h.split(":", 1)[-1] for h in header]
    schema = pa.schema([(n, _arrow_type(n)) for n in names])
    spool = tempfile.SpooledTemporaryFile(max_size=32 * 2**20)
    with export_slot(request), pq.ParquetWriter(spool, schema, compression="zstd") as writer:
        for rows in batches:
            writer.write_table(pa.table({n: [r[k] for r in rows] for k, n in enumerate(names)}, schema=schema))
    size = spool.tell()
    spool.seek(0)

    def chunks() -> Iterator[bytes]:
        with spool:
            while block := spool.read(2**20):
                yield block

    return StreamingResponse(chunks(), media_type="application/vnd.apache.parquet",
                             headers={"Content-Disposition": 'attachment; filename="catalog.parquet"',
                                      "Content-Length": str(size)})


def _arrow_type(name: str) -> Any:
    """The Parquet column type of an exported field (parameters are numbers; metrics by kind)."""
    import pyarrow as pa

    from service.store.models import METRIC_COLUMNS

    kind = METRIC_COLUMNS.get(name, float)
    if name == "id":
        return pa.int64()
    return {bool: pa.bool_(), int: pa.int64(), str: pa.string()}.get(kind, pa.float64())


@router.get("/api/v1/shells/sample", response_model=SampleOut,
            dependencies=[ReadKey], responses={422: {"description": "unknown filter"}})
def sample_shells(request: Request, session: SessionDep,
                  fields: str = Query(description="comma-separated numeric metrics"),
                  limit: int = Query(default=2000, ge=1, le=20000)) -> dict[str, Any]:
    """The filtered catalog thinned to at most ``limit`` shells (every ``step``-th id), as columns."""
    return store.sample_shells(session, _filters(request, {"fields", "limit"}),
                               [f for f in fields.split(",") if f], limit)


@router.get("/api/v1/runs", response_model=RunsOut, response_model_exclude_unset=True, dependencies=[ReadKey],
            responses={401: {"description": "owner=me without a valid key"}})
def runs(session: SessionDep,
         owner: Annotated[Literal["me"] | None, Query(description="me: only the runs of the asking key")] = None,
         x_api_key: Annotated[str | None, Header()] = None) -> dict[str, Any]:
    """The latest sweeps and campaigns with their progress (``owner=me``: the asking key's alone)."""
    mine = None
    if owner == "me":
        from service.store.auth import key_info

        info = key_info(session, x_api_key)
        if info is None:
            raise HTTPException(status_code=401, detail="owner=me needs a valid X-API-Key header")
        mine = info[0]
    return store.list_runs(session, owner=mine)


@router.get("/api/v1/fields", response_model=FieldsOut, response_model_exclude_none=True,
            responses={422: {"description": "unknown filter"}})
def fields(request: Request, varying: bool = Query(
        default=False, description="also name the parameters and metrics that differ between the shells the "
                                   "other (filter) parameters select")) -> dict[str, Any]:
    """Metric columns (with kind) and numeric design parameters the filters accept; with ``varying``, which of
    them vary in the selection (what is worth an axis: a column that is the same in every shell is not)."""
    info = store.fields_info()
    if varying:
        if request.app.state.settings.reads_need_key:
            from service.api.deps import reader

            with request.app.state.sessions() as session:
                reader(session, request.app.state.settings, request.headers.get("x-api-key"))
        params, metrics = store.varying_columns(request.app.state.engine, _filters(request, {"varying"}))
        info["varying"] = {"parameters": params, "metrics": metrics}
    return info


@router.get("/api/v1/shells/{shell_id}/geometry", response_model=GeometryOut, dependencies=[ReadKey],
            responses={404: {"description": "unknown shell"}})
def shell_geometry(shell_id: RowId, session: SessionDep) -> dict[str, Any]:
    """The flat pattern (strut ends, kinds, outlines, feet), the membrane triangles, and the form."""
    from core.knit.plan import section_names
    from core.shell.cable_net import cable_net
    from core.shell.pattern import strut_pattern

    shell = store.get_shell(session, shell_id)
    if shell is None or shell["design"] is None:
        raise HTTPException(status_code=404, detail=f"no shell {shell_id}")
    design = store.design_from_request(shell["design"], None, None)
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    return {"flat": {"ends": pattern.ends.tolist(), "kind": pattern.kind.tolist(),
                     "outlines": pattern.outlines.tolist(), "feet": pattern.feet.tolist()},
            "triangles": net.triangles.tolist(), "form": shell["form"], "metrics": shell["metrics"],
            "sections": section_names(pattern, design)}


@router.get("/api/v1/shells/{shell_id}/thumbnail.svg", dependencies=[ReadKey], response_class=Response,
            responses={200: {"content": {"image/svg+xml": {}}}, 404: {"description": "unknown shell"}})
def shell_thumbnail(shell_id: RowId, session: SessionDep) -> Response:
    """The form as a small axonometric line drawing (SVG, 160 x 120): the dashboard's and Design Explorer's
    picture of a shell. A shell whose form was not found is drawn flat (its pattern on the ground)."""
    from core.shell.pattern import strut_pattern
    from core.shell.preview import thumbnail_svg

    shell = store.get_shell(session, shell_id)
    if shell is None or shell["design"] is None:
        raise HTTPException(status_code=404, detail=f"no shell {shell_id}")
    form = shell["form"]
    if form:
        nodes = np.asarray(form["nodes"], dtype=float)
        struts = np.asarray([(m["i"], m["j"]) for m in form["struts"]], dtype=int).reshape(-1, 2)
        cables = np.asarray([(m["i"], m["j"]) for m in form["cables"]], dtype=int).reshape(-1, 2)
        feet = np.asarray(form["feet"], dtype=int)
    else:
        try:
            pattern = strut_pattern(store.design_from_request(shell["design"], None, None))
            nodes = np.c_[pattern.ends, np.zeros(len(pattern.ends))]
            struts = np.c_[np.arange(0, 2 * pattern.n_struts, 2), np.arange(1, 2 * pattern.n_struts, 2)]
            feet = pattern.feet
        except store.CatalogError:  # a stored design this version no longer builds: an empty picture
            nodes, struts, feet = np.zeros((0, 3)), np.zeros((0, 2), dtype=int), np.zeros(0, dtype=int)
        cables = np.zeros((0, 2), dtype=int)
    verdict = (shell["metrics"] or {}).get("verdict") or "not evaluated"
    svg = thumbnail_svg(nodes, struts, cables, feet, title=f"shell {shell_id}: {verdict}")
    return Response(svg, media_type="image/svg+xml", headers={"Cache-Control": "private, max-age=3600"})


@router.get("/api/v1/shells/{shell_id}", response_model=ShellOut,
            dependencies=[ReadKey], responses={404: {"description": "unknown shell"}})
def read_shell(shell_id: RowId, session: SessionDep) -> dict[str, Any]:
    shell = store.get_shell(session, shell_id)
    if shell is None:
        raise HTTPException(status_code=404, detail=f"no shell {shell_id}")
    return shell


@router.get("/health", response_model=HealthOut,
            responses={503: {"description": "the database does not answer"}})
async def health(request: Request) -> dict[str, Any]:
    """Queue and worker counts; 503 (not a plain 500) while the database is unreachable. It runs on
    threads and database connections of its own (``HEALTH_THREADS``): a crowd of requests holding
    every thread or connection of the server's pools cannot keep a load balancer's probe waiting."""
    import anyio

    def probe() -> dict[str, Any]:
        with request.app.state.health_sessions() as session:
            try:
                session.execute(text("SELECT 1"))
                settings = request.app.state.settings
                return store.health(session, settings.sqlite_path, settings.min_free_disk_mb)
            except OperationalError as exc:
                raise HTTPException(status_code=503, detail=f"database unavailable: {error_text(exc)}") from None

    limiter = request.app.state.health_threads
    return await anyio.to_thread.run_sync(probe, limiter=limiter)
