"""The whole service with real processes: uvicorn API, worker processes, SQLite and PostgreSQL."""

from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from service.store.auth import create_key
from service.store.models import Job, Result
from tests.support.processes import env_for, start, start_api, stop, wait_sweep

pytestmark = pytest.mark.serial  # timing bounds or a CPU hog: run alone, after the parallel part (Makefile)

SWEEP = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3], "course_stretch": [1.8, 2.1]},
         "method": "sobol", "n": 16, "seed": 1}


def _key(url: str) -> str:
    engine = create_engine(url)
    with Session(engine) as s:
        token = create_key(s, "test")
        s.commit()
    engine.dispose()
    return token


def _counts(url: str) -> tuple[dict[str, int], list[int]]:
    engine = create_engine(url)
    with Session(engine) as s:
        status = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
        per_design = list(s.scalars(select(func.count()).select_from(Result).group_by(Result.design_id)).all())
    engine.dispose()
    return status, per_design


def _health_seeing(base: str, workers: int, seconds: float = 30.0) -> dict:
    """/health once it sees ``workers`` workers (each announces itself once its imports are done: on a
    loaded machine one worker can finish a short sweep before the other has), or at the deadline."""
    deadline = time.monotonic() + seconds
    health = httpx.get(base + "/health").json()
    while health["workers_seen"] < workers and time.monotonic() < deadline:
        time.sleep(0.5)
        health = httpx.get(base + "/health").json()
    return health


def _filters_answer_as_stored(base: str, every: list[dict[str, Any]]) -> None:
    """Catalog filters on metrics (a bound, a verdict, any of several) and on design parameters select exactly
    the shells the stored metrics say."""
    threshold = sorted(i["apex_height"] for i in every)[len(every) // 2]
    # the sketch model passes as "form only", never "feasible" (no structural verdict)
    assert not any(i["feasible"] for i in every)
    got = httpx.get(base + "/api/v1/shells", params={"verdict": "form only", "min_apex_height": threshold,
                                                      "limit": 1000}).json()["items"]
    expected = {i["id"] for i in every if i["verdict"] == "form only" and i["apex_height"] >= threshold}
    assert expected and {i["id"] for i in got} == expected
    both = {i["id"] for i in httpx.get(base + "/api/v1/shells", params={"verdict": "infeasible,form only",
                                                                      "limit": 1000}).json()["items"]}
    assert both == {i["id"] for i in every if i["verdict"] in ("infeasible", "form only")}
    # and filters on design parameters too (stored as JSON, filtered in SQL on both databases)
    cut = sorted(i["params"]["wale_stretch"] for i in every)[len(every) // 2]
    got = httpx.get(base + "/api/v1/shells", params={"min_wale_stretch": cut, "max_course_stretch": 2.0,
                                                      "limit": 1000}).json()["items"]
    expected = {i["id"] for i in every
                if i["params"]["wale_stretch"] >= cut and i["params"]["course_stretch"] <= 2.0}
    assert expected and {i["id"] for i in got} == expected


def test_sweep_through_api_and_workers(migrated: str, tmp_path: Path) -> None:
    url = migrated
    key = _key(url)
    env = env_for(url)
    log = tmp_path / "service.log"
    api, base = start_api(env, log)
    workers = [start(["worker"], env, log) for _ in range(2)]
    try:
        assert httpx.post(base + "/api/v1/sweeps", json=SWEEP).status_code == 401
        r = httpx.post(base + "/api/v1/sweeps", json=SWEEP, headers={"X-API-Key": key})
        assert r.status_code == 202, r.text
        location = r.headers["Location"]
        progress = wait_sweep(base, location, SWEEP["n"])
        assert progress["done"] == SWEEP["n"] and progress["failed"] == 0
        health = _health_seeing(base, 2)
        assert health["workers_seen"] == 2 and health["queue_depth"] == 0  # idle workers are seen too
        status, per_design = _counts(url)
        assert status == {"done": SWEEP["n"]}
        assert per_design and all(c == 1 for c in per_design)  # every design computed exactly once
        # the catalog answers filters exactly as the stored metrics say
        every = httpx.get(base + "/api/v1/shells", params={"limit": 1000}).json()["items"]
        assert len(every) == len(per_design)
        _filters_answer_as_stored(base, every)
        # keyset paging walks the same set once, in order
        seen, cursor = [], None
        while True:
            params = {"sort": "apex_height", "order": "desc", "limit": 3}
            if cursor:
                params["cursor"] = cursor
            page = httpx.get(base + "/api/v1/shells", params=params).json()
            seen += [i["apex_height"] for i in page["items"]]
            cursor = page["next_cursor"]
            if not cursor:
                break
        assert seen == sorted((i["apex_height"] for i in every), reverse=True)
        shell = httpx.get(base + f"/api/v1/shells/{every[0]['id']}").json()
        assert len(shell["form"]["nodes"]) == 180 and shell["design"]["n_petals"] == 3
        # the same design again completes at once from the catalog
        job = httpx.post(base + "/api/v1/jobs", json={"design": shell["design"]}, headers={"X-API-Key": key})
        assert job.status_code == 202 and job.json()["status"] == "done" and job.json()["result"]
    finally:
        codes = [stop(w) for w in workers]
        stop(api)
    assert codes == [0, 0], log.read_text()[-3000:]


def test_killed_worker_jobs_are_reclaimed_exactly_once(sqlite_url: str, tmp_path: Path) -> None:
    from service.store.migrate import upgrade

    upgrade(sqlite_url)
    key = _key(sqlite_url)
    # one claim takes the whole sweep, so the worker holds many leased jobs for a while; each result
    # is stored as it is computed (not with the batch's others), so some are done while the rest
    # are still held when the worker is killed
    env = env_for(sqlite_url, KNITSHELL_LEASE_SECONDS="2", KNITSHELL_CLAIM_BATCH="12",
                  KNITSHELL_STORE_EVERY_SECONDS="0")
    log = tmp_path / "crash.log"
    api, base = start_api(env, log)
    victim = start(["worker"], env, log)
    try:
        r = httpx.post(base + "/api/v1/sweeps", json={**SWEEP, "n": 12}, headers={"X-API-Key": key})
        location = r.headers["Location"]
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            p = httpx.get(base + location).json()
            if p["running"] > 0 and p["done"] >= 1:
                break
            time.sleep(0.05)
        victim.send_signal(signal.SIGKILL)
        victim.wait()
        held = httpx.get(base + location).json()["running"]
        assert held > 0  # the killed worker left leased jobs behind
        rescuer = start(["worker"], env, log)
        progress = wait_sweep(base, location, 12)
        assert stop(rescuer) == 0
    finally:
        stop(api)
    assert progress["done"] == 12 and progress["failed"] == 0
    status, per_design = _counts(sqlite_url)
    assert status == {"done": 12} and all(c == 1 for c in per_design)


def test_four_sqlite_workers_never_hit_database_is_locked(sqlite_url: str, tmp_path: Path) -> None:
    from service.store.migrate import upgrade

    upgrade(sqlite_url)
    key = _key(sqlite_url)
    env = env_for(sqlite_url, KNITSHELL_CLAIM_BATCH="1", KNITSHELL_POLL_SECONDS="0.05")
    log = tmp_path / "contention.log"
    api, base = start_api(env, log)
    workers = [start(["worker"], env, log) for _ in range(4)]
    try:
        r = httpx.post(base + "/api/v1/sweeps", json={**SWEEP, "n": 32}, headers={"X-API-Key": key})
        progress = wait_sweep(base, r.headers["Location"], 32)
    finally:
        codes = [stop(w) for w in workers]
        stop(api)
    assert progress["failed"] == 0 and codes == [0, 0, 0, 0]
    text = log.read_text()
    assert "database is locked" not in text, text[-3000:]


def test_a_job_asks_for_gradients_and_a_worker_stores_them(migrated: str, tmp_path: Path) -> None:
    """POST /jobs with ``gradients``: a real worker process form-finds the design, differentiates its metrics and
    stores them; the job's status carries the same numbers as ``core.explore.gradients`` in this process, and they
    agree with central differences of whole evaluations. The same request again completes at once from the
    catalog; a parameter that is no continuous design field is a 422 naming its entry, and nothing is queued."""
    from core.explore.gradients import gradients
    from core.shell.evaluation import evaluate
    from core.shell.presets import preset

    key = _key(migrated)
    env = env_for(migrated)
    log = tmp_path / "service.log"
    api, base = start_api(env, log)
    worker = start(["worker"], env, log)
    names = ["cable_ea", "upward_bias"]
    body = {"preset": "pavilion-2019-linear", "gradients": names}
    try:
        headers = {"X-API-Key": key}
        bad = httpx.post(base + "/api/v1/jobs", json={**body, "gradients": ["cable_ea", "rows", "colour"]},
                         headers=headers)
        assert bad.status_code == 422, bad.text
        fields = {".".join(map(str, e["loc"])): e["msg"] for e in bad.json()["errors"]}
        assert "integer parameter" in fields["body.gradients.1"]
        assert "no numeric design parameter" in fields["body.gradients.2"] and "body.gradients.0" not in fields
        r = httpx.post(base + "/api/v1/jobs", json=body, headers=headers)
        assert r.status_code == 202, r.text
        deadline = time.monotonic() + 300
        while (job := httpx.get(base + r.headers["Location"]).json())["status"] not in ("done", "failed"):
            assert time.monotonic() < deadline, job
            time.sleep(0.3)
        assert job["status"] == "done" and job["gradients_of"] == sorted(names), job
        stored = job["gradients"]
        assert stored["differentiable"] and set(stored["parameters"]) == set(names)
        again = httpx.post(base + "/api/v1/jobs", json=body, headers=headers).json()
        assert again["status"] == "done" and again["gradients"] == stored  # from the catalog, not recomputed
    finally:
        code = stop(worker)
        stop(api)
    assert code == 0, log.read_text()[-3000:]
    design = preset("pavilion-2019-linear")
    mine = gradients(design, names, evaluation=evaluate(design, compute="form")).as_json()
    for metric in ("apex_height", "max_strut_compression"):
        for p in names:
            assert stored["gradient"][metric][p] == pytest.approx(mine["gradient"][metric][p], rel=1e-9, abs=1e-12)
    # against whole evaluations: central differences in cable_ea, step 1e-3 of it
    h = 1e-3 * design.cable_ea
    apex = [evaluate(design.model_copy(update={"cable_ea": design.cable_ea + s * h}),
                     compute="form").metrics["apex_height"] for s in (1, -1)]
    assert stored["gradient"]["apex_height"]["cable_ea"] == pytest.approx((apex[0] - apex[1]) / (2 * h), rel=1e-4)
