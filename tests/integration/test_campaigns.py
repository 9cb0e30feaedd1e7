"""Campaigns end to end: the API, a driver process and worker processes on SQLite and
PostgreSQL; killing the driver loses and repeats nothing and changes no point; bad specs are 422."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import httpx
import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from core.explore.objective import CampaignSpec
from core.explore.optimizer import local_evaluator, search
from core.shell.presets import PRESETS
from service.store.models import CampaignEvaluation, Job, Worker
from tests.integration.test_end_to_end import _key
from tests.support.processes import env_for, start, start_api, stop

pytestmark = pytest.mark.serial  # timing bounds or a CPU hog: run alone, after the parallel part (Makefile)

SPEC = {"preset": "study-1-10", "variables": {"wale_stretch": [1.9, 2.4], "footprint_contraction": [0.45, 0.75]},
        "objective": {"maximize": "apex_height"}, "constraints": {"min_opening_height": [">=", 0.2]},
        "budget": 30, "seed": 4, "parallelism": 4}


def _wait(base: str, location: str, until, timeout: float = 300) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        st = httpx.get(base + location, timeout=10).json()
        if until(st):
            return st
        time.sleep(0.3)
    raise AssertionError(f"campaign did not get there in {timeout} s: {st}")


def _drivers(url: str) -> int:
    """Driver processes that ever announced themselves (one row each, on entering their loop)."""
    engine = create_engine(url)
    with Session(engine) as s:
        n = s.scalar(select(func.count()).select_from(Worker).where(Worker.role == "driver")) or 0
    engine.dispose()
    return int(n)


def _wait_driver_up(url: str, before: int, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while _drivers(url) <= before:
        assert time.monotonic() < deadline, "the driver never started its loop"
        time.sleep(0.1)


def _rows(url: str, cid: int) -> tuple[list[dict], list[int]]:
    engine = create_engine(url)
    with Session(engine) as s:
        points = [r.point for r in s.scalars(select(CampaignEvaluation).where(CampaignEvaluation.campaign_id == cid)
                                             .order_by(CampaignEvaluation.seq))]
        per_design = list(s.scalars(select(func.count()).select_from(Job).where(Job.campaign_id == cid)
                                    .group_by(Job.design_id)))
    engine.dispose()
    return points, per_design


def _uninterrupted(body: dict) -> list[dict]:
    spec = CampaignSpec.model_validate(body)
    record: list = []
    search(spec, local_evaluator(spec, PRESETS[body["preset"]], record))
    return [p for p, _, _ in record]


def test_campaign_through_api_driver_and_workers(migrated: str, tmp_path: Path) -> None:
    url, key = migrated, _key(migrated)
    env = env_for(url)
    log = tmp_path / "service.log"
    api, base = start_api(env, log)
    procs = [start(["worker"], env, log), start(["driver"], env, log)]
    try:
        r = httpx.post(base + "/api/v1/campaigns", json=SPEC, headers={"X-API-Key": key})
        assert r.status_code == 202, r.text
        location = r.headers["Location"]
        st = _wait(base, location, lambda s: s["status"] in ("done", "failed"))
        assert st["status"] == "done", st
        assert st["evaluations"] == SPEC["budget"] == len(st["history"])
        assert st["best_value"] == min(st["history"])
        best = st["best"]
        assert best["shell_id"] and best["metrics"]["min_opening_height"] >= 0.2
        assert st["best_value"] == pytest.approx(-best["metrics"]["apex_height"])
        shell = httpx.get(base + st["links"]["best_shell"]).json()
        assert shell["metrics"]["apex_height"] == best["metrics"]["apex_height"]
        assert httpx.get(base + "/health").json()["drivers_seen"] == 1
        png = httpx.get(base + st["links"]["history_png"], timeout=60)  # the first plot imports matplotlib
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        cid = int(location.rsplit("/", 1)[1])
        points, per_design = _rows(url, cid)
        assert len(points) == SPEC["budget"] and all(c == 1 for c in per_design)
        assert points == _uninterrupted(SPEC)  # the queue changes nothing the search sees
        # the campaign's shells in the catalog: its Pareto front, and nothing from elsewhere
        front = httpx.get(base + "/api/v1/shells/pareto", params={
            "objectives": "apex_height:max,footprint_diameter:min", "campaign": cid}).json()["items"]
        mine = httpx.get(base + "/api/v1/shells", params={"campaign": cid, "limit": 1000}).json()["items"]
        assert front and {i["id"] for i in front} <= {i["id"] for i in mine}
        assert len(mine) == len({tuple(sorted(p.items())) for p in points})
    finally:
        for p in [*procs, api]:
            stop(p)


def test_killed_driver_resumes_without_losing_or_repeating(sqlite_url: str, tmp_path: Path) -> None:
    from service.store.migrate import upgrade

    upgrade(sqlite_url)
    key = _key(sqlite_url)
    env = env_for(sqlite_url)
    log = tmp_path / "service.log"
    api, base = start_api(env, log)
    worker = start(["worker"], env, log)
    first = start(["driver"], env, log)
    body = {**SPEC, "budget": 24, "seed": 6}
    try:
        r = httpx.post(base + "/api/v1/campaigns", json=body, headers={"X-API-Key": key})
        location = r.headers["Location"]
        _wait(base, location, lambda s: s["evaluations"] >= 10)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
        killed_at = httpx.get(base + location).json()["evaluations"]
        assert killed_at < body["budget"]
        second = start(["driver"], env, log)  # takes the campaign over once the dead driver's lease expires
        _wait(base, location, lambda s: s["evaluations"] >= killed_at + 4)
        assert stop(second) == 0  # SIGTERM: the campaign is handed back at once, its state saved
        up = _drivers(sqlite_url)
        third = start(["driver"], env, log)
        st = _wait(base, location, lambda s: s["status"] in ("done", "failed"))
        _wait_driver_up(sqlite_url, up)  # the campaign may have ended already: stop a driver that runs
        assert stop(third) == 0
        assert st["status"] == "done" and st["evaluations"] == body["budget"]
        points, per_design = _rows(sqlite_url, int(location.rsplit("/", 1)[1]))
        assert len(points) == body["budget"] and all(c == 1 for c in per_design)  # none lost, none repeated
        assert points == _uninterrupted(body)  # and the same points as a run nobody killed
    finally:
        for p in (worker, api):
            stop(p)


def test_bad_campaigns_are_422_naming_the_field_and_cancel_works(migrated: str) -> None:
    from fastapi.testclient import TestClient

    from service.api.main import create_app
    from service.store.auth import create_key
    from service.store.settings import Settings

    app = create_app(Settings(database_url=migrated, max_campaign_budget=500))
    with Session(app.state.engine) as s:
        key = create_key(s, "t")
        s.commit()
    with TestClient(app) as c:
        c.headers["X-API-Key"] = key
        for change, field in (({"variables": {"colour": [0, 1]}}, "colour"),
                              ({"variables": {"stagger": [0.6, 0.2]}}, "empty bounds"),
                              ({"budget": 0}, "budget"), ({"budget": 501}, "at most 500"),
                              ({"preset": "nope"}, "nope"),
                              ({"variables": {"wale_strut_lengths[7]": [0.1, 0.2]}}, "wale_strut_lengths[7] is past")):
            r = c.post("/api/v1/campaigns", json={**SPEC, **change})
            assert r.status_code == 422 and field in r.text, (change, r.text)
        assert c.post("/api/v1/campaigns", json=SPEC, headers={"X-API-Key": "wrong"}).status_code == 401
        r = c.post("/api/v1/campaigns", json=SPEC)
        assert r.status_code == 202
        location = r.headers["Location"]
        assert c.get(location).json()["status"] == "queued"
        assert c.delete(location).json()["status"] == "cancelled"
        assert c.get("/api/v1/campaigns/999999").status_code == 404
    app.state.engine.dispose()


GRADIENT = {"preset": "pavilion-2019-linear", "variables": {"cable_ea": [60000, 150000], "anisotropy": [2.5, 4.0]},
            "objective": {"minimize": "max_strut_compression"}, "constraints": {"apex_height": [">=", 3.15]},
            "budget": 15, "method": "gradient"}


def test_a_gradient_campaign_runs_through_the_queue_and_resumes(sqlite_url: str, tmp_path: Path) -> None:
    """The 'gradient' method through the API, a driver and a worker: each point a job that also differentiates its
    form. Its driver killed after three evaluations, the next replays them from the catalog (the search is
    deterministic) and goes on: the same points as a run in this process that nobody killed, none computed twice.
    It ends on the constraint (the apex at 3.15 m: less compression needs a lower apex), at the lower bound of the
    cables' stiffness, below every point of a random sample that keeps the apex up."""
    from core.explore.optimizer import local_differentiator
    from core.explore.sampling import sample
    from core.shell.evaluation import evaluate
    from core.shell.presets import preset
    from service.store.migrate import upgrade

    upgrade(sqlite_url)
    key = _key(sqlite_url)
    env = env_for(sqlite_url)
    log = tmp_path / "service.log"
    api, base = start_api(env, log)
    worker = start(["worker"], env, log)
    first = start(["driver"], env, log)
    try:
        r = httpx.post(base + "/api/v1/campaigns", json=GRADIENT, headers={"X-API-Key": key})
        assert r.status_code == 202, r.text
        location = r.headers["Location"]
        _wait(base, location, lambda s: s["evaluations"] >= 3)
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
        up = _drivers(sqlite_url)
        second = start(["driver"], env, log)
        st = _wait(base, location, lambda s: s["status"] in ("done", "failed"))
        _wait_driver_up(sqlite_url, up)
        assert stop(second) == 0
    finally:
        for p in (worker, api):
            stop(p)
    assert st["status"] == "done" and "converged" in st["message"], st
    points, per_design = _rows(sqlite_url, int(location.rsplit("/", 1)[1]))
    assert all(c == 1 for c in per_design) and len(points) == st["evaluations"] <= GRADIENT["budget"]
    spec = CampaignSpec.model_validate(GRADIENT)
    record: list = []
    mine = search(spec, lambda _: [], differentiate=local_differentiator(spec, PRESETS["pavilion-2019-linear"], record))
    assert points == [p for p, _ in record]
    best = st["best"]["metrics"]
    assert best["apex_height"] == pytest.approx(3.15, abs=1e-6)
    assert st["best_value"] == pytest.approx(mine.best_value) == pytest.approx(best["max_strut_compression"])
    assert mine.best_point["cable_ea"] == pytest.approx(60000.0)
    for point in sample({"cable_ea": (60000.0, 150000.0), "anisotropy": (2.5, 4.0)}, method="random", n=12, seed=3):
        m = evaluate(preset("pavilion-2019-linear").model_copy(update=point), compute="form").metrics
        if m["apex_height"] >= 3.15:
            assert m["max_strut_compression"] >= best["max_strut_compression"] - 1e-6
