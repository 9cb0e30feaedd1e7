"""Knit exports as queued work: asked for, computed by a worker, polled, downloaded,
cached per shell, options and solver version; checked at the door; capped; an export nobody
waits for stops its knitout check. In process (TestClient on a real SQLite file) with the worker's
own export function, and once through the real server and a real worker process."""

from __future__ import annotations

import io
import json
import multiprocessing as mp
import threading
import time
import zipfile
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import update
from sqlalchemy.orm import Session

from core.shell.presets import PRESETS, preset
from core.versions import SOLVER_VERSION
from service.api.main import create_app
from service.store import exports
from service.store.auth import create_key
from service.store.models import Export, Result, Worker
from service.store.queue import enqueue
from service.store.settings import Settings
from tests.support.api import keyed_client
from workers.loop import work_next_export


@pytest.fixture
def client(migrated: str):
    with keyed_client(migrated) as c:
        yield c
    c.app.state.engine.dispose()


def _stored_shell(client: TestClient, params: dict) -> int:
    with Session(client.app.state.engine) as s:
        job = enqueue(s, params)
        res = Result(design_id=job.design_id, solver_version=SOLVER_VERSION, status="converged", metrics={})
        s.add(res)
        s.commit()
        return res.id


def _work(client: TestClient) -> int:
    """What a worker does between design jobs: every waiting export, one after another."""
    n = 0
    while work_next_export(client.app.state.engine, "test-worker", client.app.state.settings):
        n += 1
    return n


def _get(client: TestClient, shell: int, **params: str) -> httpx.Response:
    """GET the export's one URL; when nobody asked for it yet, POST it, let a worker compute it and GET again."""
    r = client.get(f"/api/v1/shells/{shell}/export", params=params)
    if r.status_code == 404:
        assert r.json()["type"] == "/problems/not-exported", r.text
        assert client.post(f"/api/v1/shells/{shell}/exports", json=params).status_code == 202
        assert _work(client) >= 1
        r = client.get(f"/api/v1/shells/{shell}/export", params=params)
    return r


def test_an_export_is_queued_polled_downloaded_and_then_cached(client: TestClient) -> None:
    shell = _stored_shell(client, preset("study-1-10").model_dump(mode="json"))
    unasked = client.get(f"/api/v1/shells/{shell}/export", params={"format": "manifest"})
    assert unasked.status_code == 404 and unasked.headers["content-type"] == "application/problem+json"
    assert unasked.json()["type"] == "/problems/not-exported" and "POST" in unasked.json()["detail"]
    assert _work(client) == 0  # a GET queues nothing
    r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "manifest"})
    assert r.status_code == 202, r.text
    queued = r.json()
    assert queued["status"] == "queued" and queued["progress"] == 0 and queued["download"] is None
    assert r.headers["Location"] == f"/api/v1/exports/{queued['id']}"
    again = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "manifest"})
    assert again.status_code == 202 and again.json()["id"] == queued["id"]  # one computation for many askers
    polled = client.get(f"/api/v1/shells/{shell}/export", params={"format": "manifest"})
    assert polled.status_code == 202 and polled.json()["id"] == queued["id"]  # under way: its status, a read
    assert _work(client) == 1
    status = client.get(r.headers["Location"]).json()
    assert status["status"] == "done" and status["progress"] == 1 and status["check"] == "not run"
    manifest = client.get(status["download"])
    assert manifest.status_code == 200 and manifest.headers["content-type"] == "application/json"
    assert [s["name"] for s in manifest.json()["sections"]] == ["petal-1", "petal-2", "petal-3"]
    assert len(manifest.json()["pockets"]) == 180
    cached = client.get(f"/api/v1/shells/{shell}/export", params={"format": "manifest"})
    assert cached.status_code == 200 and cached.content == manifest.content
    assert _work(client) == 0  # served from the cache: nothing computed again
    done = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "manifest"})
    assert done.status_code == 200 and done.json()["status"] == "done"

    r = _get(client, shell, format="glb")
    assert r.status_code == 200 and r.content[:4] == b"glTF"
    r = _get(client, shell, format="knitout", section="petal-1", validate="true")
    assert r.status_code == 200 and r.text.startswith(";!knitout-2\n")
    assert r.headers["X-Knitout-Check"] == "passed"
    r = _get(client, shell, validate="false")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    names = set(zipfile.ZipFile(io.BytesIO(r.content)).namelist())
    assert {"manifest.json", "petal-3.k", "petal-3-stitchmap.png", "shell.3dm", "shell.obj", "struts.csv"} <= names
    r = _get(client, shell, format="assembly")
    assert set(zipfile.ZipFile(io.BytesIO(r.content)).namelist()) == {
        "struts.csv", "footings.csv", "insertion-order.csv", "assembly.png"}


def test_export_errors_are_named_at_the_door_or_stored_with_the_reason(client: TestClient) -> None:
    shell = _stored_shell(client, preset("study-1-10").model_dump(mode="json"))
    r = client.get(f"/api/v1/shells/{shell}/export", params={"format": "dxf"})
    assert r.status_code == 422 and "format" in json.dumps(r.json()["errors"]) and "format" in r.json()["detail"]
    for r in (client.get(f"/api/v1/shells/{shell}/export", params={"format": "knitout", "section": "petal-9"}),
              client.post(f"/api/v1/shells/{shell}/exports", json={"format": "knitout", "section": "petal-9"})):
        assert r.status_code == 422 and "petal-1" in r.text and "section" in r.text
    assert client.post(f"/api/v1/shells/{shell}/exports", json={"format": "zip", "colour": 1}).status_code == 422
    assert client.get("/api/v1/shells/999999/export").status_code == 404
    assert client.post("/api/v1/shells/999999/exports", json={}).status_code == 404
    assert client.get("/api/v1/exports/999999").status_code == 404
    assert client.get("/api/v1/exports/999999/download").status_code == 404

    from core.shell.design import Design

    crowded = Design(**{**PRESETS["pavilion-2019-linear"], "machine": {"pockets_per_course": 1}})
    bad = _stored_shell(client, crowded.model_dump(mode="json"))
    picture = client.get(f"/api/v1/shells/{bad}/export", params={"format": "stitchmap", "section": "petal-1-upper"})
    assert picture.status_code == 409 and "petal-1-upper" in picture.json()["detail"]  # computed in the request
    r = client.post(f"/api/v1/shells/{bad}/exports", json={"format": "manifest"})
    assert r.status_code == 202
    assert client.get(f"/api/v1/exports/{r.json()['id']}/download").status_code == 409  # not done yet
    _work(client)
    status = client.get(f"/api/v1/exports/{r.json()['id']}").json()
    assert status["status"] == "failed" and "cannot be knitted" in status["error"], status
    r = client.get(f"/api/v1/shells/{bad}/export", params={"format": "manifest"})
    assert r.status_code == 409 and "petal-1-upper" in r.json()["detail"]
    assert _work(client) == 0  # the failure is cached like a file: the same shell fails the same way


def test_exports_need_a_key_and_the_stitch_map_picture_is_cached(client: TestClient) -> None:
    shell = _stored_shell(client, preset("study-1-10").model_dump(mode="json"))
    key = client.headers.pop("X-API-Key")
    try:
        assert client.get(f"/api/v1/shells/{shell}/export", params={"format": "manifest"}).status_code == 401
        assert client.post(f"/api/v1/shells/{shell}/exports", json={}).status_code == 401
        assert client.get("/api/v1/exports/1").status_code == 401
        assert client.get("/api/v1/exports/1/download").status_code == 401
        t0 = time.perf_counter()
        png = client.get(f"/api/v1/shells/{shell}/export", params={"format": "stitchmap", "section": "petal-2"})
        first = time.perf_counter() - t0
        assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
        again = client.get(f"/api/v1/shells/{shell}/export", params={"format": "stitchmap", "section": "petal-2"})
        assert again.content == png.content
    finally:
        client.headers["X-API-Key"] = key
    with Session(client.app.state.engine) as s:
        row = exports.find_export(s, shell, exports.ExportOptions(format="stitchmap", section="petal-2",
                                                                    validate="false"))
        assert row is not None and row.status == "done" and row.size == len(png.content), first


@pytest.mark.serial  # its bounds are seconds of the interpreter's progress: run alone
def test_progress_is_reported_and_an_export_nobody_waits_for_stops_its_check(migrated: str) -> None:
    """The knitout check of three sections takes the interpreter about half a minute; a client
    polls for a while, sees the progress rise, then leaves: within the abandon time (3 s) plus a
    report period the worker stops, kills the interpreter processes and stores the export as
    cancelled. Asking again queues it again."""
    c = keyed_client(migrated, export_abandon_seconds=3.0)
    shell = _stored_shell(c, preset("study-1-10").model_dump(mode="json"))
    r = c.post(f"/api/v1/shells/{shell}/exports", json={"format": "knitout", "validate": "true"})
    export_id = r.json()["id"]
    worker = threading.Thread(target=_work, args=(c,))
    t0 = time.monotonic()
    worker.start()
    seen: list[tuple[float, str]] = []
    while time.monotonic() - t0 < 12:
        s = c.get(f"/api/v1/exports/{export_id}").json()
        seen.append((s["progress"], s["stage"] or ""))
        time.sleep(0.5)
    left = time.monotonic()
    worker.join(timeout=60)
    stopped = time.monotonic() - left
    assert not worker.is_alive()
    status = c.get(f"/api/v1/exports/{export_id}").json()
    assert status["status"] == "cancelled" and "no client asked" in status["error"], status
    assert 2.5 < stopped < 8, stopped  # the abandon time and one report, not the check's half minute
    progress = [p for p, _ in seen]
    assert progress == sorted(progress) and progress[-1] > 0.5, seen
    assert any("knitout check" in stage for _, stage in seen), seen
    assert not [p for p in mp.active_children() if p.is_alive()]  # the interpreter processes are gone
    assert c.post(f"/api/v1/shells/{shell}/exports", json={"format": "knitout", "validate": "true"}).json()[
        "status"] == "queued"
    c.app.state.engine.dispose()


def test_the_cap_holds_across_workers_and_a_dead_workers_export_is_taken_again(migrated: str) -> None:
    c = keyed_client(migrated, max_concurrent_exports=1)
    engine = c.app.state.engine
    shell = _stored_shell(c, preset("study-1-10").model_dump(mode="json"))
    a = c.post(f"/api/v1/shells/{shell}/exports", json={"format": "manifest"}).json()["id"]
    b = c.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj"}).json()["id"]
    kw = {"lease_seconds": 60.0, "dead_after_seconds": 8.0, "cap": 1, "abandon_seconds": 120.0, "max_attempts": 2}
    with Session(engine) as s:
        s.add_all([Worker(owner="w1", role="worker", last_seen=time.time()),
                   Worker(owner="w2", role="worker", last_seen=time.time())])
        s.commit()
    first = exports.claim_export(engine, "w1", **kw)
    assert first is not None and first[0] == a
    assert exports.claim_export(engine, "w2", **kw) is None  # the one slot is taken
    with Session(engine) as s:  # w1 stops heartbeating (killed)
        s.execute(update(Worker).where(Worker.owner == "w1").values(last_seen=time.time() - 30))
        s.commit()
    again = exports.claim_export(engine, "w2", **kw)
    assert again is not None and again[0] == a  # taken over at once, not after the lease
    assert exports.renew_export(engine, "w1", a, 60.0) is None  # the dead worker's lease is gone
    assert exports.complete_export(engine, "w2", a, filename="m.json", media_type="application/json",
                                   content=b"{}", check="not run")
    second = exports.claim_export(engine, "w2", **kw)
    assert second is not None and second[0] == b
    with Session(engine) as s:  # w2 dies too, and the export has had its attempts
        s.execute(update(Worker).where(Worker.owner == "w2").values(last_seen=time.time() - 30))
        s.execute(update(Export).where(Export.id == b).values(attempts=2))
        s.commit()
    assert exports.claim_export(engine, "w1", **kw) is None
    status = c.get(f"/api/v1/exports/{b}").json()
    assert status["status"] == "failed" and "each of its 2 attempts" in status["error"]
    c.app.state.engine.dispose()


def test_an_export_through_the_real_server_and_a_worker_process(migrated: str, tmp_path: Path) -> None:
    from tests.support.processes import env_for, start, start_api, stop

    env = env_for(migrated)
    api, base = start_api(env, tmp_path / "api.log")
    worker = start(["worker"], {**env, "KNITSHELL_WORKER_NICE": "3"}, tmp_path / "worker.log")
    try:
        engine = create_app(Settings(database_url=migrated)).state.engine
        with Session(engine) as s:
            key = create_key(s, "e2e")
            job = enqueue(s, preset("study-1-10").model_dump(mode="json"))
            res = Result(design_id=job.design_id, solver_version=SOLVER_VERSION, status="converged", metrics={})
            s.add(res)
            s.commit()
            shell = res.id
        headers = {"X-API-Key": key}
        r = httpx.post(f"{base}/api/v1/shells/{shell}/exports", json={"format": "assembly"}, headers=headers)
        assert r.status_code == 202, r.text
        deadline = time.monotonic() + 120
        while (s := httpx.get(base + r.headers["Location"], headers=headers).json())["status"] != "done":
            assert s["status"] in ("queued", "running") and time.monotonic() < deadline, s
            time.sleep(0.5)
        z = zipfile.ZipFile(io.BytesIO(httpx.get(base + s["download"], headers=headers).content))
        assert "insertion-order.csv" in z.namelist() and s["size"] > 0
        import os

        # the worker 3 steps below the process that started it (worker_nice), the API at the same priority
        assert os.getpriority(os.PRIO_PROCESS, worker.pid) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + 3)
        assert os.getpriority(os.PRIO_PROCESS, api.pid) == os.getpriority(os.PRIO_PROCESS, 0)
        engine.dispose()
    finally:
        stop(worker)
        stop(api)


def test_a_shell_the_catalog_knows_cannot_be_knitted_is_refused_at_the_door(client: TestClient) -> None:
    """Its row says ``fabricable`` false: a knit export is a 409 with the fabrication reasons at once (it used to be
    queued and fail in a worker); its geometry still exports; nothing is queued."""
    from sqlalchemy import select

    from core.shell.design import Design
    from core.shell.fabrication import fabrication
    from core.shell.pattern import strut_pattern

    # two columns of units 0.5 m apart: four pockets a course, past the machine's two carriers
    wide = Design(n_petals=2, rows=1, columns=2, petal_length=1.0, row_spacing=0.5, column_spacing=0.5,
                  hub_radius=0.8, petal_base_width=1.2, petal_tip_width=1.2, course_strut_length=0.8,
                  wale_strut_lengths=(0.8,), course_stretch=2.0, wale_stretch=2.0, cross_angle=0.0, stagger=0.0,
                  column_offset=0.0)
    reasons = fabrication(strut_pattern(wide), wide).reasons
    assert reasons
    why = reasons[0]
    shell = _stored_shell(client, wide.model_dump(mode="json"))
    with Session(client.app.state.engine) as s:
        s.execute(update(Result).where(Result.id == shell).values(fabricable=False))
        s.commit()
    for r in (client.get(f"/api/v1/shells/{shell}/export", params={"format": "knitout"}),
              client.post(f"/api/v1/shells/{shell}/exports", json={"format": "zip"})):
        assert r.status_code == 409 and why in r.json()["detail"] and "cannot be knitted" in r.text, r.text
    assert client.get(f"/api/v1/shells/{shell}/export", params={"format": "obj"}).status_code == 404  # not asked
    assert client.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj"}).status_code == 202
    with Session(client.app.state.engine) as s:
        formats = [o["format"] for o in s.scalars(select(Export.options).where(Export.shell_id == shell))]
    assert formats == ["obj"], formats  # no knit export was queued
