"""API contract in-process (FastAPI TestClient on a real SQLite file): validation, auth, errors."""

from __future__ import annotations

import csv
import io

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from core.versions import SOLVER_VERSION
from service.api.main import create_app
from service.store.auth import create_key
from service.store.settings import Settings
from tests.support.api import keyed_client


@pytest.fixture
def client(migrated: str):
    with keyed_client(migrated, max_sweep_points=50, max_body_bytes=4096) as c:
        yield c
    c.app.state.engine.dispose()


def _fields(response) -> list[str]:
    problem = response.json()
    assert response.headers["content-type"] == "application/problem+json", response.text
    assert problem["status"] == response.status_code and problem["type"] == "/problems/invalid-input", problem
    assert isinstance(problem["detail"], str) and problem["title"] == "Invalid input", problem
    return [".".join(str(p) for p in e["loc"]) for e in problem["errors"]]


def test_bad_design_is_422_naming_the_field(client: TestClient) -> None:
    r = client.post("/api/v1/jobs", json={"preset": "pavilion-2019-linear", "overrides": {"wale_stretch": 0.2}})
    assert r.status_code == 422 and any("wale_stretch" in f for f in _fields(r))
    r = client.post("/api/v1/jobs", json={"preset": "nope"})
    assert r.status_code == 422 and "pavilion-2019-linear" in r.text
    r = client.post("/api/v1/jobs", json={"design": {"n_petals": 0}})
    assert r.status_code == 422 and any("n_petals" in f for f in _fields(r))
    r = client.post("/api/v1/jobs", json={"design": {}, "preset": "pavilion-2019-linear"})
    assert r.status_code == 422


def test_sweep_limits_and_names(client: TestClient) -> None:
    base = {"preset": "study-1-10", "method": "sobol", "seed": 1}
    r = client.post("/api/v1/sweeps", json={**base, "vary": {"wale_stretch": [1.8, 2.2]}, "n": 51})
    assert r.status_code == 422 and "at most 50 points" in r.text
    r = client.post("/api/v1/sweeps", json={**base, "vary": {"colour": [1, 2]}, "n": 4})
    assert r.status_code == 422 and "vary.colour" in ".".join(_fields(r)) + r.text
    r = client.post("/api/v1/sweeps", json={**base, "vary": {"wale_stretch": [0.1, 0.5]}, "n": 4})
    assert r.status_code == 422 and "wale_stretch must be >= 1.0" in r.text  # outside the field's bounds
    r = client.post("/api/v1/sweeps", json={**base, "vary": {"wale_stretch": [1.8, 2.2]}, "n": 4, "method": "magic"})
    assert r.status_code == 422


def test_inconsistent_points_are_failed_jobs_with_reasons(client: TestClient) -> None:
    """Within the bounds, a low wale stretch draws struts too long for the petal: those points
    are stored as failed with why; the rest are queued."""
    body = {"preset": "pavilion-2019-linear", "vary": {"wale_stretch": [1.0, 2.4]}, "method": "grid", "n": 8, "seed": 0}
    r = client.post("/api/v1/sweeps", json=body)
    assert r.status_code == 202, r.text
    p = client.get(r.headers["Location"]).json()
    assert p["n"] == 8 and p["failed"] >= 1 and p["queued"] >= 1 and p["failed"] + p["queued"] == 8
    from sqlalchemy import select

    from service.store.models import Job

    with Session(client.app.state.engine) as s:
        errors = s.scalars(select(Job.error).where(Job.status == "failed")).all()
    assert errors and all(e.startswith("invalid design: ") and "wale strut" in e for e in errors)
    # the API lists them with their reasons, a page at a time
    where = r.headers["Location"] + "/jobs"
    first = client.get(where, params={"status": "failed", "limit": 1}).json()
    assert len(first["items"]) == 1 and first["items"][0]["error"].startswith("invalid design: ")
    seen, after = [], 0
    while True:
        page = client.get(where, params={"status": "failed", "limit": 1, "after": after}).json()
        seen += page["items"]
        if page["next_after"] is None:
            break
        after = page["next_after"]
    assert len(seen) == p["failed"] and [j["id"] for j in seen] == sorted(j["id"] for j in seen)
    assert sorted(j["error"] for j in seen) == sorted(errors)
    every = client.get(where, params={"limit": 1000}).json()["items"]
    assert len(every) == 8 and {j["status"] for j in every} == {"failed", "queued"}
    assert client.get("/api/v1/sweeps/999/jobs").status_code == 404
    assert client.get(where, params={"status": "lost"}).status_code == 422


def test_sweep_is_reproducible_and_deduplicated(client: TestClient) -> None:
    body = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "lhs", "n": 5, "seed": 7}
    a = client.post("/api/v1/sweeps", json=body)
    b = client.post("/api/v1/sweeps", json=body)
    assert a.status_code == b.status_code == 202
    assert a.headers["Location"] != b.headers["Location"]
    from sqlalchemy import func, select

    from service.store.models import Design

    with Session(client.app.state.engine) as s:
        assert s.scalar(select(func.count()).select_from(Design)) == 5  # same seed, same five designs


def test_writes_need_a_key_and_unknown_ids_are_404(client: TestClient) -> None:
    r = client.post("/api/v1/jobs", json={"preset": "study-1-10"}, headers={"X-API-Key": "wrong"})
    assert r.status_code == 401
    for path in ("/api/v1/jobs/999", "/api/v1/sweeps/999", "/api/v1/shells/999"):
        assert client.get(path).status_code == 404
    assert client.get("/api/v1/shells", params={"min_colour": 1}).status_code == 422
    assert client.get("/api/v1/shells", params={"cursor": "garbage"}).status_code == 422
    assert client.get("/api/v1/shells", params={"min_apex_height": "high"}).status_code == 422


def test_body_size_limit(client: TestClient) -> None:
    r = client.post("/api/v1/jobs", json={"design": {"x": "y" * 5000}})
    assert r.status_code == 413 and "limit" in r.text


def test_openapi_documents_location_headers(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    post = spec["paths"]["/api/v1/sweeps"]["post"]
    assert "Location" in post["responses"]["202"]["headers"]
    assert "422" in post["responses"]


def test_pareto_and_design_explorer_export(client: TestClient) -> None:
    """Store three results directly, then read the front and the CSV back."""
    from service.store.models import Result
    from service.store.queue import enqueue

    values = [(3.0, 1.0), (2.5, 0.9), (2.0, 1.2)]  # apex (max), petal width (min)
    with Session(client.app.state.engine) as s:
        for k, (apex, width) in enumerate(values):
            job = enqueue(s, {"n_petals": 3, "wale_stretch": 1.8 + 0.1 * k})
            s.add(Result(design_id=job.design_id, solver_version=SOLVER_VERSION,
                         status="converged", metrics={}, apex_height=apex, petal_width=width, feasible=True))
        s.commit()
    r = client.get("/api/v1/shells/pareto", params={"objectives": "apex_height:max,petal_width:min"})
    assert r.status_code == 200, r.text
    front = sorted((i["apex_height"], i["petal_width"]) for i in r.json()["items"])
    assert front == [(2.5, 0.9), (3.0, 1.0)]  # (2.0, 1.2) is beaten by both
    assert client.get("/api/v1/shells/pareto", params={"objectives": "apex_height"}).status_code == 422
    csv_text = client.get("/api/v1/shells/export.csv").text
    lines = list(csv.reader(io.StringIO(csv_text)))
    # Design Explorer's columns: only what varies between the three (a one-variable sweep: one in: column)
    assert lines[0] == ["id", "in:wale_stretch", "out:petal_width", "out:apex_height", "img"], lines[0]
    assert len(lines) == 4 and [float(r[1]) for r in lines[1:]] == pytest.approx([1.8, 1.9, 2.0])
    assert all(r[-1] == f"http://testserver/api/v1/shells/{r[0]}/thumbnail.svg" for r in lines[1:])
    every = next(csv.reader(io.StringIO(client.get("/api/v1/shells/export.csv", params={"columns": "all"}).text)))
    assert {"in:n_petals", "out:feasible", "out:status", "img"} <= set(every) and len(every) > 60
    one = next(csv.reader(io.StringIO(client.get("/api/v1/shells/export.csv", params={"min_apex_height": 2.9}).text)))
    assert one == every  # a single shell: nothing to compare, every column kept
    thumb = client.get(lines[1][-1].replace("http://testserver", ""))
    assert thumb.status_code == 200 and thumb.headers["content-type"] == "image/svg+xml"
    import xml.etree.ElementTree as ET

    svg = ET.fromstring(thumb.text)  # well-formed, though this stored design does not build: nothing drawn
    paths = svg.findall("{http://www.w3.org/2000/svg}path")
    assert svg.get("width") == "160" and len(paths) == 2 and paths[1].get("d") == ""
    import pyarrow.parquet as pq

    r = client.get("/api/v1/shells/export.parquet", params={"min_apex_height": 2.4})
    assert r.status_code == 200
    table = pq.read_table(io.BytesIO(r.content)).to_pydict()
    assert sorted(table["apex_height"]) == [2.5, 3.0] and "wale_stretch" in table and "feasible" in table
    assert client.get("/api/v1/shells/export.parquet", params={"min_colour": 1}).status_code == 422


def test_a_physical_design_is_stored_with_its_structural_verdict(client: TestClient) -> None:
    """A worker's row for a physical design (the structure stage runs by default there): the
    structural columns are filterable, and the geometry carries each strut's utilization and each
    load case's deflected form for the dashboard."""
    from core.shell.design import Design
    from core.shell.materials import KnitMaterial, j_curve
    from service.store.queue import claim, complete, enqueue
    from workers.task import run_design

    small = dict(membrane_model="physical", rows=2, columns=2, petal_length=2.0, row_spacing=0.6, column_spacing=0.4)
    # the default knit lets this small shell come down under its weight: no load case, no demand stored
    fallen = run_design(Design(**small).model_dump(mode="json"))
    assert fallen["stage"] == "structure" and fallen["structurally_sound"] is False
    assert fallen["load_factor"] == 0.0 and fallen["max_strut_utilization"] is None
    # a knit stiff enough to stand under its weight: its load cases run, demands from those that stand (at
    # 3000 N/m the self-weight case sits on a limit point: it stood with one set of numpy, scipy and MKL
    # builds and fell with another; at 6000 three of the four cases stand)
    knit = KnitMaterial(wale=j_curve(6000.0), course=j_curve(3000.0))
    params = Design(**small, knit=knit).model_dump(mode="json")
    engine = client.app.state.engine
    with Session(engine) as s:
        enqueue(s, params)
        s.commit()
    (job_id, design_id), = claim(engine, "t", 1, 60.0)
    row = run_design(params)
    assert row["stage"] == "structure" and row["structurally_sound"] in (True, False)
    assert complete(engine, "t", job_id, design_id, row)
    page = client.get("/api/v1/shells", params={
        "stage": "structure", "structurally_sound": str(row["structurally_sound"]),
        "max_max_strut_utilization": row["max_strut_utilization"] + 1.0})
    assert page.status_code == 200, page.text
    items = page.json()["items"]
    assert len(items) == 1 and items[0]["max_strut_utilization"] == pytest.approx(row["max_strut_utilization"])
    none = client.get("/api/v1/shells", params={"max_max_strut_utilization": row["max_strut_utilization"] / 2 - 1e-9})
    assert none.json()["items"] == []
    g = client.get(f"/api/v1/shells/{items[0]['id']}/geometry").json()
    assert len(g["form"]["strut_utilization"]) == len(g["form"]["struts"])
    assert set(g["form"]["load_cases"]) == {"self_weight", "wind", "visitor_push", "apex_load"}
    # a linear design skips the stage: nothing it needs
    linear = run_design(Design(rows=2, columns=2, petal_length=2.0, row_spacing=0.6,
                               column_spacing=0.4).model_dump(mode="json"))
    assert linear["stage"] == "form" and linear["structurally_sound"] is None


def test_health_is_503_while_the_database_is_down() -> None:
    """A load balancer reads /health; an unreachable database is a 503 with the
    reason, not a plain-text 500."""
    app = create_app(Settings(database_url="postgresql+psycopg://nobody@127.0.0.1:1/none"))
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/health")
    assert r.status_code == 503 and "database unavailable" in r.json()["detail"]
    app.state.engine.dispose()


def _cursor(values: object) -> str:
    import base64
    import json

    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode()


def test_hostile_inputs_are_422_naming_the_field_never_500(client: TestClient) -> None:
    """What a fuzzer and an attacker sent, on both databases."""
    bad_cursors = [_cursor(["text", 1]), _cursor([1.0, 2**70]), _cursor([1.0, "1"]), _cursor([[1], 1]),
                   _cursor([True, 1]), _cursor([None, 0]), "A" * 5000]
    for cursor in bad_cursors:
        r = client.get("/api/v1/shells", params={"sort": "apex_height", "cursor": cursor})
        assert r.status_code == 422 and _fields(r) == ["query.cursor"], (cursor[:40], r.text)
    r = client.get("/api/v1/shells", params={"cursor": _cursor([3, 2**40])})
    assert r.status_code == 422, r.text
    for params, field in (({"sweep": str(2**70)}, "query.sweep"), ({"campaign": "-3"}, "query.campaign"),
                          ({"min_apex_height": "nan"}, "query.min_apex_height"),
                          ({"max_pocket_intersections": "inf"}, "query.max_pocket_intersections")):
        r = client.get("/api/v1/shells", params=params)
        assert r.status_code == 422 and _fields(r) == [field], (params, r.text)
    for path in ("/api/v1/shells/{}", "/api/v1/jobs/{}", "/api/v1/sweeps/{}", "/api/v1/campaigns/{}",
                 "/api/v1/shells/{}/geometry"):
        r = client.get(path.format(2**31))
        assert r.status_code == 422, (path, r.text)
        assert client.get(path.format(2**31 - 1)).status_code == 404
    # NaN and Infinity are not JSON numbers: refused at the door, whatever field holds them
    for raw in ('{"preset": "study-1-10", "overrides": {"row_spacing": NaN}}',
                '{"preset": "study-1-10", "vary": {"wale_stretch": [1.9, Infinity]}, "n": 4}'):
        path = "/api/v1/jobs" if "vary" not in raw else "/api/v1/sweeps"
        r = client.post(path, content=raw, headers={"content-type": "application/json"})
        assert r.status_code == 422 and ("NaN" in r.text or "Infinity" in r.text), r.text
    r = client.post("/api/v1/sweeps", json={"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "n": True})
    assert r.status_code == 422 and _fields(r) == ["body.n"], r.text
    base = {"preset": "study-1-10", "budget": 10, "seed": 1}
    campaigns = {
        "constraints.colour": {"constraints": {"colour": [">=", 1]}},
        "constraints.apex_height": {"constraints": {"apex_height": [">=", "high"]}},
        "constraints.stage": {"constraints": {"stage": [">=", 2]}},
        "objective": {"objective": {"maximize": "beauty"}},
        "variables": {"variables": {"\u0000\u202e": [0, 1e308]}},
        "budget": {"budget": True},
    }
    for field, extra in campaigns.items():
        r = client.post("/api/v1/campaigns", json={**base, **extra})
        assert r.status_code == 422, (field, r.text)
        assert any(f.endswith(field) or f == field for f in _fields(r)), (field, _fields(r))
    from sqlalchemy import func, select

    from service.store.models import Campaign

    with Session(client.app.state.engine) as s:
        assert s.scalar(select(func.count()).select_from(Campaign)) == 0  # none was queued to burn a budget


def test_the_door_counts_received_bytes_and_wants_a_key_first(client: TestClient) -> None:
    """A chunked body (no Content-Length) stops at the limit like a declared one; a write without a
    key is refused before its body is read; only the dashboard's own files are static."""
    def chunks():
        for _ in range(1000):
            yield b"x" * 1024

    r = client.post("/api/v1/jobs", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and "limit" in r.text
    anonymous = client.post("/api/v1/jobs", content=chunks(), headers={"X-API-Key": ""})
    assert anonymous.status_code == 401
    page = client.get("/")
    assert page.headers["x-frame-options"] == "DENY" and "frame-ancestors 'none'" in page.headers[
        "content-security-policy"] and page.headers["x-content-type-options"] == "nosniff"
    assert client.get("/static/app.js").status_code == 200
    for leak in ("package-lock.json", "package.json", "node_modules/echarts/package.json", "index.html"):
        assert client.get(f"/static/{leak}").status_code == 404, leak


def test_exports_need_a_key_stream_in_batches_and_are_capped(client: TestClient) -> None:
    """Bulk and knit exports are the expensive reads: a key by default; the CSV streams batch by
    batch (every shell once, in id order); past max_concurrent_exports a 503 with Retry-After."""
    from tests.support.seed import seed_catalog

    url = str(client.app.state.engine.url.render_as_string(hide_password=False))
    seed_catalog(url, 4500, real=1)
    key = client.headers.pop("X-API-Key")
    try:
        assert client.get("/api/v1/shells/export.csv").status_code == 401
        assert client.get("/api/v1/shells/export.parquet").status_code == 401
        shell = client.get("/api/v1/shells", params={"limit": 1}).json()["items"][0]["id"]
        assert client.get(f"/api/v1/shells/{shell}/export", params={"format": "manifest"}).status_code == 401
        assert client.get("/api/v1/shells", params={"limit": 1}).status_code == 200  # cheap reads stay open
    finally:
        client.headers["X-API-Key"] = key
    rows = client.get("/api/v1/shells/export.csv").text.strip().splitlines()
    ids = [int(line.split(",", 1)[0]) for line in rows[1:]]
    assert len(ids) == 4501 and ids == sorted(set(ids))
    slots = client.app.state.export_slots
    while slots.acquire(blocking=False):  # every slot taken by exports in flight
        pass
    try:
        busy = client.get("/api/v1/shells/export.parquet")
        assert busy.status_code == 503 and busy.headers["retry-after"] == "5"
    finally:
        for _ in range(client.app.state.settings.max_concurrent_exports):
            slots.release()
    import io

    import pyarrow.parquet as pq

    table = pq.read_table(io.BytesIO(client.get("/api/v1/shells/export.parquet").content))
    assert table.num_rows == 4501 and table.schema.field("feasible").type == "bool"


def test_key_scopes_expiry_and_revocation_through_the_command_line(migrated: str) -> None:
    """`knitshell apikey create --scope read`, `list`, `revoke` (real processes), and what the API
    then lets each key do: a read key exports but may not queue (403); a revoked or expired key is
    refused (401)."""
    import json
    import os
    import subprocess
    import sys
    from datetime import UTC, datetime, timedelta
    from pathlib import Path

    env = {**os.environ, "KNITSHELL_DATABASE_URL": migrated}

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "service.cli", "apikey", *args], capture_output=True,
                              text=True, env=env, cwd=Path(__file__).resolve().parents[2], timeout=120)

    reader = cli("create", "dashboard", "--scope", "read").stdout.strip()
    writer = cli("create", "batch", "--expires-days", "30").stdout.strip()
    bad = cli("create", "x", "--scope", "root")
    assert bad.returncode == 2 and "--scope" in bad.stderr
    keys = {k["name"]: k for k in json.loads(cli("list", "--json").stdout)}
    assert keys["dashboard"]["scope"] == "read" and keys["batch"]["scope"] == "write"
    assert keys["batch"]["state"] == "live" and keys["batch"]["expires_at"]
    app = create_app(Settings(database_url=migrated))
    with Session(app.state.engine) as s:
        expired = create_key(s, "old", "write", datetime.now(UTC) - timedelta(seconds=1))
        s.commit()
    job = {"preset": "study-1-10"}
    with TestClient(app) as c:
        assert c.post("/api/v1/jobs", json=job, headers={"X-API-Key": reader}).status_code == 403
        assert c.get("/api/v1/shells/export.csv", headers={"X-API-Key": reader}).status_code == 200
        assert c.post("/api/v1/jobs", json=job, headers={"X-API-Key": writer}).status_code == 202
        assert c.post("/api/v1/jobs", json=job, headers={"X-API-Key": expired}).status_code == 401
        revoked = cli("revoke", str(keys["batch"]["id"]))
        assert revoked.returncode == 0, revoked.stderr
        assert c.post("/api/v1/jobs", json=job, headers={"X-API-Key": writer}).status_code == 401
    assert {k["name"]: k["state"] for k in json.loads(cli("list", "--json").stdout)} == {
        "dashboard": "live", "batch": "revoked", "old": "expired"}
    missing = cli("revoke", "999")
    assert missing.returncode == 2 and "no API key 999" in missing.stderr
    app.state.engine.dispose()


def test_a_write_that_waits_past_the_lock_is_a_503_with_retry_after(sqlite_url: str, monkeypatch) -> None:
    """Another process holds SQLite's write lock past the busy timeout: the write gets a JSON 503
    with Retry-After (nothing stored), and the next request on the same connection works."""
    import sqlite3

    from service.store.migrate import upgrade

    upgrade(sqlite_url)
    monkeypatch.setenv("KNITSHELL_SQLITE_BUSY_MS", "300")
    app = create_app(Settings(database_url=sqlite_url))
    with Session(app.state.engine) as s:
        key = create_key(s, "t")
        s.commit()
    holder = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
    with TestClient(app) as c:
        holder.execute("BEGIN IMMEDIATE")
        try:
            r = c.post("/api/v1/jobs", json={"preset": "study-1-10"}, headers={"X-API-Key": key})
        finally:
            holder.execute("ROLLBACK")
            holder.close()
        assert r.status_code == 503 and r.headers["retry-after"] == "2" and "database" in r.json()["detail"]
        again = c.post("/api/v1/jobs", json={"preset": "study-1-10"}, headers={"X-API-Key": key})
        assert again.status_code == 202
    app.state.engine.dispose()


def test_each_key_has_a_quota_of_waiting_designs(migrated: str) -> None:
    """max_waiting_per_key 10: a key's queued, running and not yet expanded designs count; past the
    quota a 429 with Retry-After names the limit; another key has its own."""
    app = create_app(Settings(database_url=migrated, max_waiting_per_key=10))
    with Session(app.state.engine) as s:
        one, two = create_key(s, "one"), create_key(s, "two")
        s.commit()
    sweep = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "grid", "n": 8}
    with TestClient(app) as c:
        assert c.post("/api/v1/sweeps", json=sweep, headers={"X-API-Key": one}).status_code == 202
        full = c.post("/api/v1/sweeps", json={**sweep, "n": 4}, headers={"X-API-Key": one})
        assert full.status_code == 429 and full.headers["retry-after"] == "60", full.text
        assert "limit of 10" in full.text and "8 designs waiting" in full.text
        job = {"preset": "study-1-10", "overrides": {"wale_stretch": 2.05}}
        assert c.post("/api/v1/jobs", json=job, headers={"X-API-Key": one}).status_code == 202
        assert c.post("/api/v1/sweeps", json={**sweep, "n": 2}, headers={"X-API-Key": one}).status_code == 429
        assert c.post("/api/v1/sweeps", json=sweep, headers={"X-API-Key": two}).status_code == 202
    app.state.engine.dispose()


def test_a_nul_character_anywhere_is_a_422_and_a_500_keeps_the_security_headers(client: TestClient,
                                                                               monkeypatch) -> None:
    """PostgreSQL's text holds no NUL: a NUL in a text filter, a cursor or any query is refused at the door with the
    parameter named, on every route that filters (here on both databases; a body's are refused by its own
    fields' validation: test_hostile_inputs_are_422_naming_the_field_never_500); a server error still carries
    the security headers."""
    import base64
    import json

    for path in ("/api/v1/shells", "/api/v1/shells/pareto", "/api/v1/shells/sample", "/api/v1/shells/export.csv"):
        r = client.get(path, params={"stage": "a\x00b", "objectives": "apex_height:max"})
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["query", "stage"], (path, r.text)
        assert "NUL" in r.text and r.headers["x-content-type-options"] == "nosniff"
    cursor = base64.urlsafe_b64encode(json.dumps(["a\x00b", 1]).encode()).decode()
    r = client.get("/api/v1/shells", params={"sort": "stage", "cursor": cursor})
    assert r.status_code == 422 and "cursor" in r.text
    r = client.get("/api/v1/shells", params={"stage": "form"})
    assert r.status_code == 200  # the same filter without it answers

    from service.api.routes import shells

    def broken(*_a: object, **_k: object) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(shells.store, "list_shells", broken)
    with TestClient(client.app, raise_server_exceptions=False) as plain:
        r = plain.get("/api/v1/shells")
    assert r.status_code == 500 and r.json()["detail"] == "internal error (RuntimeError)"
    assert r.headers["x-content-type-options"] == "nosniff" and "default-src 'self'" in r.headers[
        "content-security-policy"]


def test_only_its_owner_or_an_admin_cancels_a_sweep_or_a_campaign_and_campaigns_count_against_the_quota(
        migrated: str) -> None:
    """Sweeps and campaigns are the key's that queued them: another write key's DELETE is a 403 naming the owner
    rule and changes nothing; the owner's cancels (queued designs cancelled, no more points queued); an admin key
    may cancel anyone's. A campaign is refused with 429 when its key's quota is full, and its evaluations are
    the key's."""
    from sqlalchemy import func, select

    from service.store.jobs import expand_sweeps
    from service.store.models import ApiKey, Campaign, Job

    app = create_app(Settings(database_url=migrated, max_waiting_per_key=400))
    with Session(app.state.engine) as s:
        one, two, admin = create_key(s, "one"), create_key(s, "two"), create_key(s, "boss", "admin")
        s.commit()
    sweep = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "sobol", "n": 300}
    with TestClient(app) as c:
        r = c.post("/api/v1/sweeps", json=sweep, headers={"X-API-Key": one})
        assert r.status_code == 202
        where = r.headers["Location"]
        theirs = c.delete(where, headers={"X-API-Key": two})
        assert theirs.status_code == 403 and "only its owner or an admin key" in theirs.text, theirs.text
        assert c.get(where).json()["cancelled_at"] is None
        mine = c.delete(where, headers={"X-API-Key": one}).json()
        assert mine["cancelled_at"] and mine["queued"] == 0 and mine["cancelled"] == mine["expanded"]
        assert mine["eta_s"] == 0.0
        # a sweep cancelled before its points were queued: an idle worker queues none of them
        from core.shell.presets import preset
        from service.store.jobs import submit_sweep

        with Session(app.state.engine) as s:
            key_one = s.scalar(select(ApiKey.id).where(ApiKey.name == "one"))
            lazy = submit_sweep(s, preset("study-1-10"), {"wale_stretch": [1.9, 2.3]}, "sobol", 64, 1, 10_000,
                                key_one).id
            s.commit()
        assert c.delete(f"/api/v1/sweeps/{lazy}", headers={"X-API-Key": one}).status_code == 200
        expand_sweeps(app.state.engine)
        again = c.get(f"/api/v1/sweeps/{lazy}").json()
        assert again["expanded"] == 0 and again["queued"] == 0 and again["eta_s"] == 0.0
        other = c.post("/api/v1/sweeps", json={**sweep, "n": 4}, headers={"X-API-Key": two}).headers["Location"]
        assert c.delete(other, headers={"X-API-Key": admin}).status_code == 200  # an admin key may
        assert c.delete("/api/v1/sweeps/999", headers={"X-API-Key": one}).status_code == 404
        spec = {"preset": "pavilion-2019-linear", "objective": "paper", "budget": 8, "parallelism": 2,
                "variables": {"row_spacing": [0.45, 0.62]}}
        r = c.post("/api/v1/campaigns", json=spec, headers={"X-API-Key": one})
        assert r.status_code == 202, r.text
        cid = r.json()["id"]
        with Session(app.state.engine) as s:
            assert s.get(Campaign, cid).key_id is not None
        assert c.delete(f"/api/v1/campaigns/{cid}", headers={"X-API-Key": two}).status_code == 403
        assert c.delete(f"/api/v1/campaigns/{cid}", headers={"X-API-Key": one}).json()["status"] == "cancelled"
        # a key whose quota is full queues no campaign
        assert c.post("/api/v1/sweeps", json={**sweep, "n": 399}, headers={"X-API-Key": two}).status_code == 202
        full = c.post("/api/v1/campaigns", json=spec, headers={"X-API-Key": two})
        assert full.status_code == 429 and "limit of 400" in full.text, full.text
        with Session(app.state.engine) as s:
            assert s.scalar(select(func.count()).select_from(Campaign)) == 1
            assert s.scalar(select(func.count()).select_from(Job).where(Job.campaign_id.is_not(None))) == 0
    app.state.engine.dispose()
