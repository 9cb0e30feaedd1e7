"""Jobs and sweeps: queue work (202 + Location), report status and progress."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, BackgroundTasks, HTTPException, Query, Request, Response

from service import store
from service.api.deps import ReadKey, RowId, SessionDep, SettingsDep, WriteKey, writing
from service.api.schemas import JobIn, JobOut, JobPage, SweepIn, SweepOut
from service.store.jobs import SWEEP_CHUNK

router = APIRouter(prefix="/api/v1", tags=["jobs"])

LOCATION = {"Location": {"description": "the status resource", "schema": {"type": "string"}}}
ERRORS: dict[int | str, dict[str, Any]] = {401: {"description": "API key missing or wrong"},
                                           403: {"description": "a read-scope key"},
                                           422: {"description": "invalid input, with the field and its limit"},
                                           429: {"description": "the key's waiting work is at its quota"},
                                           503: {"description": "the database is busy or down (Retry-After)"}}


@router.post("/jobs", response_model=JobOut, status_code=202, dependencies=[WriteKey],
             responses={202: {"headers": LOCATION}, **ERRORS})
def create_job(body: JobIn, session: SessionDep, settings: SettingsDep, response: Response,
               request: Request) -> dict[str, Any]:
    key_id = request.state.key_id
    design = store.design_from_request(body.design, body.preset, body.overrides)
    with writing(session):
        store.check_quota(session, key_id, 1, settings.max_waiting_per_key)
        job = store.submit_design(session, design, key_id, gradients=body.gradients)
    response.headers["Location"] = f"/api/v1/jobs/{job.id}"
    return store.job_status(session, job.id) or {}


@router.get("/jobs/{job_id}", response_model=JobOut,
            dependencies=[ReadKey], responses={404: {"description": "unknown job"}})
def read_job(job_id: RowId, session: SessionDep) -> dict[str, Any]:
    status = store.job_status(session, job_id)
    if status is None:
        raise HTTPException(status_code=404, detail=f"no job {job_id}")
    return status


@router.post("/jobs/{job_id}/retry", response_model=JobOut, status_code=202, dependencies=[WriteKey],
             responses={403: {"description": "another key's job"}, 404: {"description": "unknown job"}, **ERRORS})
def retry_job(job_id: RowId, session: SessionDep, settings: SettingsDep, request: Request) -> dict[str, Any]:
    """Queue a failed or cancelled job again, its attempts from zero (a design lost to dying workers, or a
    failure since mended): its owner or an admin key only; it counts against the owner's quota. A job in
    another state is answered as it is."""
    with writing(session):
        job = store.retry_job(session, job_id, request.state.key_id, request.state.key_scope,
                              settings.max_waiting_per_key)
        if job is None:
            raise HTTPException(status_code=404, detail=f"no job {job_id}")
    return store.job_status(session, job_id) or {}


@router.post("/sweeps", response_model=SweepOut, status_code=202, dependencies=[WriteKey],
             responses={202: {"headers": LOCATION}, **ERRORS})
def create_sweep(body: SweepIn, session: SessionDep, settings: SettingsDep, response: Response,
                 request: Request, background: BackgroundTasks) -> dict[str, Any]:
    """A sweep: the request is stored and answered at once; its points are queued in chunks after
    the answer (``expanded`` counts them): a sweep of one chunk (250 points) by this server, a
    bigger one by the workers, in turn with other owners' sweeps (a big sweep's points are not
    validated on the server's CPU, where every other request waits behind them)."""
    base = store.design_from_request(body.design, body.preset, body.overrides)
    with writing(session):
        store.check_quota(session, request.state.key_id, body.n, settings.max_waiting_per_key)
        sweep = store.submit_sweep(session, base, body.vary, body.method, body.n, body.seed,
                                   settings.max_sweep_points, request.state.key_id)
    if body.n <= SWEEP_CHUNK:
        background.add_task(store.expand_sweeps, request.app.state.engine, sweep_id=sweep.id)
    response.headers["Location"] = f"/api/v1/sweeps/{sweep.id}"
    return store.sweep_progress(session, sweep.id) or {}


@router.delete("/sweeps/{sweep_id}", response_model=SweepOut, dependencies=[WriteKey],
               responses={403: {"description": "another key's"}, 404: {"description": "unknown sweep"}})
def delete_sweep(sweep_id: RowId, session: SessionDep, request: Request) -> dict[str, Any]:
    """Cancel a sweep: no more of its points are queued and its queued designs are cancelled (those running
    finish and are stored). Only the key that queued it, or an admin key (403 otherwise)."""
    with writing(session):
        if not store.cancel_sweep(session, sweep_id, request.state.key_id, request.state.key_scope):
            raise HTTPException(status_code=404, detail=f"no sweep {sweep_id}")
    return store.sweep_progress(session, sweep_id) or {}


@router.get("/sweeps/{sweep_id}/jobs", response_model=JobPage, dependencies=[ReadKey],
            responses={404: {"description": "unknown sweep"}})
def list_sweep_jobs(sweep_id: RowId, session: SessionDep,
                    status: Annotated[Literal["queued", "running", "done", "failed", "cancelled"] | None,
                                      Query(description="only the jobs of this status")] = None,
                    after: Annotated[int, Query(ge=0, le=2**31 - 1, description="the last job id of the page before")]
                    = 0,
                    limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> dict[str, Any]:
    """A sweep's jobs, a page at a time in id order, with each one's status and, for a failed design, why
    (``?status=failed``: the designs that were not computed, and the reason each)."""
    page = store.sweep_jobs(session, sweep_id, status, after, limit)
    if page is None:
        raise HTTPException(status_code=404, detail=f"no sweep {sweep_id}")
    return page


@router.get("/sweeps/{sweep_id}", response_model=SweepOut,
            dependencies=[ReadKey], responses={404: {"description": "unknown sweep"}})
def read_sweep(sweep_id: RowId, session: SessionDep) -> dict[str, Any]:
    progress = store.sweep_progress(session, sweep_id)
    if progress is None:
        raise HTTPException(status_code=404, detail=f"no sweep {sweep_id}")
    return progress
