"""Fair, bounded and owned (issue 34), on SQLite and PostgreSQL: claims take turns across keys; equivalent
exports share one cache row; a key's exports in flight are capped; exports never take every worker from
waiting design work; the export cache is bounded in bytes (least recently used out first); downloads stream
a piece at a time under a cap; a full connection pool is a 503 while /health answers from its own; failed
work can be retried by its owner or an admin only. Each test fails on the code before it."""

from __future__ import annotations

import threading
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from core.shell.presets import preset
from core.versions import SOLVER_VERSION
from service.store import exports, queue
from service.store.auth import create_key
from service.store.models import Export, ExportStatus, Job, JobStatus, Result, Worker
from tests.support.api import keyed_client

MB = 2**20


@pytest.fixture
def client(migrated: str):
    with keyed_client(migrated, max_exports_per_key=2, max_concurrent_downloads=1, pool_timeout_seconds=1.0) as c:
        yield c
    c.app.state.engine.dispose()
    c.app.state.health_engine.dispose()


def _key(client: TestClient, scope: str = "write") -> tuple[str, int]:
    from service.store.auth import key_info

    with Session(client.app.state.engine) as s:
        token = create_key(s, scope, scope)
        s.commit()
        info = key_info(s, token)
    assert info is not None
    return token, info[0]


def _shell(client: TestClient, name: str = "study-1-10", **change: Any) -> int:
    params = {**preset(name).model_dump(mode="json"), **change}
    with Session(client.app.state.engine) as s:
        job = queue.enqueue(s, params)
        res = Result(design_id=job.design_id, solver_version=SOLVER_VERSION, status="converged", metrics={})
        s.add(res)
        job.status = JobStatus.DONE
        s.commit()
        return res.id


def _queue_jobs(engine: Any, key_id: int | None, n: int, priority: int = 0) -> list[int]:
    with Session(engine) as s:
        ids = [queue.enqueue(s, {"i": f"{key_id}-{priority}-{k}-{time.time_ns()}"}, key_id=key_id,
                             priority=priority).id for k in range(n)]
        s.commit()
    return ids


def test_claims_take_turns_across_keys_with_priorities_within_a_key(migrated: str) -> None:
    from service.store.db import make_engine

    engine = make_engine(migrated)
    try:
        hog = _queue_jobs(engine, 1, 40)  # a key's big sweep, queued first
        hog_campaign = _queue_jobs(engine, 1, 2, priority=1)  # the same key's campaign evaluations
        single = _queue_jobs(engine, 2, 1)  # another key's one job, queued last
        first = [j for j, _ in queue.claim(engine, "w1", 1, 60.0)]
        second = [j for j, _ in queue.claim(engine, "w2", 1, 60.0)]
        # one job each turn: the hog's campaign evaluation (its own priority), then the other key's job at once
        assert first == hog_campaign[:1] and second == single, (first, second)
        third = [j for j, _ in queue.claim(engine, "w3", 1, 60.0)]
        assert third == hog_campaign[1:], third  # key 2 has nothing left: the turn goes back to key 1
        _queue_jobs(engine, 2, 3)
        batch = [j for j, _ in queue.claim(engine, "w4", 6, 60.0)]
        with Session(engine) as s:
            owners = [s.get(Job, j).key_id for j in batch]  # type: ignore[union-attr]
        assert sorted(owners) == [1, 1, 1, 2, 2, 2], owners  # a batch is shared round-robin
        assert set(batch) & set(hog) and batch == sorted(batch)  # worked in id order
    finally:
        engine.dispose()


def test_equivalent_export_requests_share_one_cached_row(client: TestClient) -> None:
    shell = _shell(client, "pavilion-2019")
    ids = set()
    for h in (0.200, 0.201, 0.205, 0.21):
        r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj", "membrane_resolution": h,
                                                                   "validate": "true", "section": "petal-1-upper"})
        assert r.status_code == 202, r.text
        ids.add(r.json()["id"])
        assert r.json()["options"] == {"format": "obj", "section": None, "validate": "false", "dat": False,
                                       "membrane_resolution": 0.2}, r.json()["options"]
    assert len(ids) == 1
    # the resolution does not change a knitout program: asked with any, it is the shell's own
    k = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "knitout", "membrane_resolution": 0.3})
    assert k.status_code == 202 and "membrane_resolution" not in k.json()["options"], k.text


def test_a_key_has_a_bounded_number_of_exports_in_flight(client: TestClient) -> None:
    shell = _shell(client)
    formats = ["obj", "glb", "3dm"]
    answers = [client.post(f"/api/v1/shells/{shell}/exports", json={"format": f}) for f in formats]
    assert [a.status_code for a in answers] == [202, 202, 429], [a.text for a in answers]
    refused = answers[2]
    assert refused.headers["Retry-After"] and "KNITSHELL_MAX_EXPORTS_PER_KEY" in refused.text
    assert refused.json()["errors"][0]["loc"][-1] == "exports" and refused.json()["type"] == "/problems/quota-exceeded"
    # the same export again costs nothing new: it is the queued row
    assert client.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj"}).status_code == 202
    # another key is not held back by the first key's exports
    other, _ = _key(client, "read")
    r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "3dm"}, headers={"X-API-Key": other})
    assert r.status_code == 202, r.text
    with Session(client.app.state.engine) as s:
        assert s.scalar(select(Export.id).where(Export.id == refused.json().get("id", -1))) is None
        assert len(s.scalars(select(Export.id)).all()) == 3  # nothing of the refused request was stored


def test_exports_leave_design_work_its_share_of_the_workers(client: TestClient) -> None:
    engine = client.app.state.engine
    shell = _shell(client)
    for f in ("obj", "glb"):
        assert client.post(f"/api/v1/shells/{shell}/exports", json={"format": f}).status_code == 202
    with Session(engine) as s:
        for owner in ("w1", "w2"):
            s.add(Worker(owner=owner, role="worker", last_seen=time.time()))
        s.commit()
    _queue_jobs(engine, None, 3)  # design work waits
    claim = dict(lease_seconds=60.0, dead_after_seconds=8.0, cap=2, abandon_seconds=120.0, max_attempts=3,
                 share=0.5)
    assert exports.claim_export(engine, "w1", **claim) is not None
    assert exports.claim_export(engine, "w2", **claim) is None  # the other worker stays on the designs
    with Session(engine) as s:
        s.execute(update(Job).where(Job.status == JobStatus.QUEUED).values(status=JobStatus.DONE))
        s.commit()
    assert exports.claim_export(engine, "w2", **claim) is not None  # no design waits: exports take both


def _stored(engine: Any, shell: int, fmt: str, size: int, cap: int) -> int:
    """An export of ``size`` bytes computed by a worker and stored with the cache capped at ``cap``."""
    with Session(engine) as s:
        row = exports.request_export(s, shell, exports.ExportOptions(format=fmt, validate="false"))
        s.commit()
        ident = row.id
    claimed = exports.claim_export(engine, f"w-{fmt}", lease_seconds=60.0, dead_after_seconds=8.0, cap=8,
                                   abandon_seconds=120.0, max_attempts=3)
    assert claimed is not None and claimed[0] == ident
    assert exports.complete_export(engine, f"w-{fmt}", ident, filename=f"f.{fmt}", media_type="text/plain",
                                   content=bytes([ident % 251]) * size, check="not run", cap_bytes=cap)
    return ident


def test_the_export_cache_is_bounded_in_bytes_least_recently_used_out_first(client: TestClient) -> None:
    engine = client.app.state.engine
    shell = _shell(client)
    cap = int(2.5 * MB)
    first = _stored(engine, shell, "obj", MB, cap)
    second = _stored(engine, shell, "glb", MB, cap)
    time.sleep(0.01)
    assert client.get(f"/api/v1/exports/{first}/download").status_code == 200  # the first is used again
    third = _stored(engine, shell, "3dm", MB, cap)
    with Session(engine) as s:
        left = {i: st for i, st in s.execute(select(Export.id, Export.status))}
        total = sum(n or 0 for n in s.scalars(select(Export.size).where(Export.status == ExportStatus.DONE)))
    assert set(left) == {first, third} and total <= cap, left  # the least recently used went
    # asked for again, the evicted export is queued to be computed again
    r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "glb"})
    assert r.status_code == 202 and r.json()["status"] == "queued" and r.json()["id"] != second


def test_downloads_stream_in_pieces_under_a_cap(client: TestClient) -> None:
    engine = client.app.state.engine
    shell = _shell(client)
    size = 3 * exports.CHUNK_BYTES + 1234
    ident = _stored(engine, shell, "obj", size, 100 * MB)
    pieces = list(exports.export_chunks(engine, ident, size))
    assert [len(p) for p in pieces] == [exports.CHUNK_BYTES] * 3 + [1234]
    with Session(engine) as s:
        stored = s.scalar(select(Export.content).where(Export.id == ident))
    assert stored is not None and b"".join(pieces) == stored
    with client.stream("GET", f"/api/v1/exports/{ident}/download") as held:  # the one slot (the cap is 1)
        assert held.status_code == 200 and held.headers["content-length"] == str(size)
        busy = client.get(f"/api/v1/exports/{ident}/download")
        assert busy.status_code == 503 and busy.headers["Retry-After"], busy.text
        assert client.get("/api/v1/shells/export.csv").status_code == 503  # CSV downloads share the cap
        got = b"".join(held.iter_bytes())
    assert got == stored
    again = client.get(f"/api/v1/exports/{ident}/download")  # the slot came back when the stream ended
    assert again.status_code == 200 and again.content == stored


def test_a_full_connection_pool_is_a_503_and_health_keeps_its_own(client: TestClient) -> None:
    engine = client.app.state.engine
    held = [engine.connect() for _ in range(engine.pool.size() + engine.pool._max_overflow)]  # type: ignore[attr-defined]
    try:
        t0 = time.perf_counter()
        r = client.get("/api/v1/shells")
        assert r.status_code == 503 and r.headers["Retry-After"], r.text
        assert "database unavailable" in r.json()["detail"]
        assert r.headers["x-content-type-options"] == "nosniff"
        health = client.get("/health")
        assert health.status_code == 200, health.text
        assert time.perf_counter() - t0 < 10
    finally:
        for c in held:
            c.close()
    assert client.get("/api/v1/shells").status_code == 200


def test_the_nan_guard_reads_the_media_type_in_any_case(client: TestClient) -> None:
    body = b'{"preset": "study-1-10", "overrides": {"cable_ea": NaN}}'
    for media in ("Application/JSON", "APPLICATION/JSON; charset=utf-8"):
        r = client.post("/api/v1/jobs", content=body, headers={"Content-Type": media})
        assert r.status_code == 422 and "NaN" in r.text, (media, r.text)


def test_failed_work_is_retried_by_its_owner_or_an_admin_only(client: TestClient) -> None:
    engine = client.app.state.engine
    owner, owner_id = _key(client)
    stranger, _ = _key(client)
    admin, _ = _key(client, "admin")
    (job,) = _queue_jobs(engine, owner_id, 1)
    with Session(engine) as s:
        s.execute(update(Job).where(Job.id == job).values(status=JobStatus.FAILED, attempts=3,
                                                           error=queue.DIED))
        s.commit()
    assert client.post(f"/api/v1/jobs/{job}/retry", headers={"X-API-Key": stranger}).status_code == 403
    r = client.post(f"/api/v1/jobs/{job}/retry", headers={"X-API-Key": owner})
    assert r.status_code == 202 and r.json()["status"] == "queued", r.text
    with Session(engine) as s:
        row = s.get(Job, job)
        assert row is not None and row.attempts == 0 and row.error is None
    assert client.post("/api/v1/jobs/999999/retry", headers={"X-API-Key": admin}).status_code == 404

    shell = _shell(client)
    r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj"}, headers={"X-API-Key": owner})
    export = r.json()["id"]
    with Session(engine) as s:
        s.execute(update(Export).where(Export.id == export).values(
            status=ExportStatus.FAILED, attempts=3, error="worker lost 3 times: ..."))
        s.commit()
    assert client.post(f"/api/v1/exports/{export}/retry", headers={"X-API-Key": stranger}).status_code == 403
    r = client.post(f"/api/v1/exports/{export}/retry", headers={"X-API-Key": admin})
    assert r.status_code == 202 and r.json()["status"] == "queued" and r.json()["attempts"] == 0, r.text


def test_an_export_whose_worker_keeps_dying_fails_as_worker_lost(client: TestClient) -> None:
    engine = client.app.state.engine
    shell = _shell(client)
    export = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "obj"}).json()["id"]
    claim = dict(lease_seconds=0.01, dead_after_seconds=8.0, cap=2, abandon_seconds=120.0, max_attempts=2)
    for _ in range(2):  # claimed, and the lease runs out (the worker was killed)
        assert exports.claim_export(engine, "doomed", **claim) is not None
        time.sleep(0.05)
    assert exports.claim_export(engine, "next", **claim) is None
    status = client.get(f"/api/v1/exports/{export}").json()
    assert status["status"] == "failed" and status["error"].startswith("worker lost 2 times"), status


def test_a_stitch_map_that_cannot_be_knitted_is_computed_once(client: TestClient) -> None:
    from core.shell.design import Design
    from core.shell.presets import PRESETS

    crowded = Design(**{**PRESETS["pavilion-2019-linear"], "machine": {"pockets_per_course": 1}})
    shell = _shell(client, "pavilion-2019-linear", machine=crowded.model_dump(mode="json")["machine"])
    params = {"format": "stitchmap", "section": "petal-1-upper"}
    first = client.get(f"/api/v1/shells/{shell}/export", params=params)
    assert first.status_code == 409, first.text
    calls: list[int] = []
    import service.export.bundle as bundle

    real = bundle.export_shell
    lock = threading.Lock()

    def counted(*a: Any, **k: Any) -> Any:
        with lock:
            calls.append(1)
        return real(*a, **k)

    bundle.export_shell = counted  # type: ignore[assignment]
    try:
        again = client.get(f"/api/v1/shells/{shell}/export", params=params)
    finally:
        bundle.export_shell = real  # type: ignore[assignment]
    assert again.status_code == 409 and again.json()["detail"] == first.json()["detail"]
    assert calls == []  # answered from the cached failure


def test_health_reports_a_full_disk_and_why_a_live_worker_may_not_be_seen(migrated: str) -> None:
    if not migrated.startswith("sqlite"):
        with keyed_client(migrated) as c:  # PostgreSQL's disk is the server's: not reported
            assert c.get("/health").json()["disk_free_mb"] is None
        return
    with keyed_client(migrated, min_free_disk_mb=1e12) as c:  # more than any disk here: this one is "full"
        _queue_jobs(c.app.state.engine, None, 1)
        h = c.get("/health").json()
        assert h["status"] == "degraded" and h["disk_free_mb"] > 0, h
        assert any("MB free" in w and "writes" in w for w in h["warnings"]), h
        assert any("cannot write its heartbeat" in w for w in h["warnings"]), h
    with keyed_client(migrated) as c:
        h = c.get("/health").json()
        assert not any("MB free" in w for w in h["warnings"]), h


def test_one_key_holds_at_most_its_share_of_the_download_slots(migrated: str) -> None:
    with keyed_client(migrated, max_concurrent_downloads=4, max_downloads_per_key=1) as c:
        engine = c.app.state.engine
        shell = _shell(c)
        ident = _stored(engine, shell, "obj", 2 * exports.CHUNK_BYTES, 100 * MB)
        other, _ = _key(c, "read")
        with c.stream("GET", f"/api/v1/exports/{ident}/download") as held:
            assert held.status_code == 200
            mine = c.get(f"/api/v1/exports/{ident}/download")
            assert mine.status_code == 429 and "KNITSHELL_MAX_DOWNLOADS_PER_KEY" in mine.text, mine.text
            theirs = c.get(f"/api/v1/exports/{ident}/download", headers={"X-API-Key": other})
            assert theirs.status_code == 200 and len(theirs.content) == 2 * exports.CHUNK_BYTES
            held.read()
        assert c.get(f"/api/v1/exports/{ident}/download").status_code == 200
        c.app.state.engine.dispose()
        c.app.state.health_engine.dispose()


def test_costly_requests_are_rate_limited_per_key(migrated: str) -> None:
    with keyed_client(migrated, costly_per_second=0.5, costly_burst=3) as c:
        codes = [c.get("/api/v1/shells/export.csv").status_code for _ in range(4)]
        assert codes == [200, 200, 200, 429], codes
        r = c.get("/api/v1/shells/export.csv")
        assert r.status_code == 429 and int(r.headers["Retry-After"]) >= 1 and "KNITSHELL_COSTLY" in r.text
        other, _ = _key(c, "read")  # another key has its own bucket
        assert c.get("/api/v1/shells/export.csv", headers={"X-API-Key": other}).status_code == 200
        assert c.get("/api/v1/shells").status_code == 200  # a plain read is not costly
        c.app.state.engine.dispose()
        c.app.state.health_engine.dispose()


def test_runs_list_the_asking_keys_own_with_owner_me(client: TestClient) -> None:
    sweep = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "sobol", "n": 4}
    other, _ = _key(client)
    mine = client.post("/api/v1/sweeps", json=sweep).json()["id"]
    theirs = client.post("/api/v1/sweeps", json=sweep, headers={"X-API-Key": other}).json()["id"]
    everyone = {s["id"] for s in client.get("/api/v1/runs").json()["sweeps"]}
    assert {mine, theirs} <= everyone
    assert {s["id"] for s in client.get("/api/v1/runs", params={"owner": "me"}).json()["sweeps"]} == {mine}
    assert client.get("/api/v1/runs", params={"owner": "me"}, headers={"X-API-Key": "ks_wrong"}).status_code == 401
    assert client.get("/api/v1/runs", params={"owner": "them"}).status_code == 422
