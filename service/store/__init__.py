"""The store: settings, the database engine, the schema, the job queue and the catalog queries,
one layer that the API, the workers and the command line all use.

``settings`` (one Settings class, also read by ``migrations/env.py``) -> ``db`` (engines) ->
``models`` (the schema and its state enums) -> ``migrate`` -> ``queue`` (enqueue, claim under a
lease, heartbeat, complete, fail) -> ``requests`` (designs and sweep ranges from a request, with
errors that name the field) -> ``jobs`` (jobs and sweeps) -> ``filters``, ``cursor``, ``shells``
(the catalog), ``exports`` (knit exports as queued work with a cached file) -> ``campaigns`` ->
``status`` (runs and health); ``auth`` holds the API keys.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from core._lazy import front_door

if TYPE_CHECKING:
    from service.store.campaigns import campaign_status, cancel_campaign, submit_campaign
    from service.store.jobs import (
        cancel_sweep,
        check_quota,
        expand_sweeps,
        job_status,
        retry_job,
        submit_design,
        submit_sweep,
        sweep_count,
        sweep_jobs,
        sweep_progress,
    )
    from service.store.requests import CatalogError, design_from_request
    from service.store.shells import (
        catalog_rows,
        fields_info,
        find_shell,
        get_shell,
        list_shells,
        pareto,
        sample_shells,
        varying_columns,
    )
    from service.store.status import health, list_runs

__all__ = [
    "CatalogError", "campaign_status", "cancel_campaign", "cancel_sweep", "check_quota", "design_from_request",
    "expand_sweeps",
    "catalog_rows",
    "fields_info", "find_shell",
    "get_shell", "health", "job_status", "list_runs", "retry_job", "list_shells", "pareto", "sample_shells",
    "submit_campaign",
    "submit_design", "submit_sweep", "sweep_count", "sweep_jobs", "sweep_progress", "varying_columns",
]
_HOMES = {
    "campaign_status": "campaigns", "cancel_campaign": "campaigns", "submit_campaign": "campaigns",
    "cancel_sweep": "jobs", "check_quota": "jobs", "expand_sweeps": "jobs", "job_status": "jobs", "retry_job": "jobs",
    "submit_design": "jobs",
    "submit_sweep": "jobs",
    "sweep_count": "jobs", "sweep_jobs": "jobs",
    "sweep_progress": "jobs", "CatalogError": "requests", "design_from_request": "requests",
    "catalog_rows": "shells", "fields_info": "shells", "find_shell": "shells", "get_shell": "shells",
    "list_shells": "shells",
    "pareto": "shells", "sample_shells": "shells", "varying_columns": "shells", "health": "status",
    "list_runs": "status",
}
__getattr__, __dir__ = front_door(__name__, _HOMES)
