"""The service's pure parts, without a database: claim sizing, cursors, filters, the request guard and
the mapping of the store's errors to HTTP answers (an app of one route each, served in process)."""

from __future__ import annotations

import base64
import json

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from sqlalchemy.dialects import postgresql, sqlite

from service.api.errors import install
from service.api.guard import Guard
from service.store import cursor
from service.store.filters import conditions
from service.store.jobs import QuotaExceeded
from service.store.requests import CatalogError
from service.store.settings import Settings
from workers.loop import claim_size


@pytest.mark.parametrize(("mean", "expected"), [(None, 4), (10.0, 4), (0.01, 100), (1e-9, 200), (0.1, 10)])
def test_claims_are_about_claim_seconds_of_work_within_their_bounds(mean: float | None, expected: int) -> None:
    settings = Settings(claim_batch=4, claim_seconds=1.0, max_claim_batch=200)
    assert claim_size(settings, mean) == expected


def test_claims_never_exceed_the_maximum_even_before_a_job_time_is_known() -> None:
    assert claim_size(Settings(claim_batch=50, max_claim_batch=8), None) == 8


def test_a_cursor_round_trips_and_anything_else_is_refused() -> None:
    token = cursor.encode([2.5, 17])
    assert cursor.decode(token, float) == [2.5, 17]
    forged = [
        base64.urlsafe_b64encode(json.dumps(v).encode()).decode()
        for v in ([2.5, 0], [2.5, 2**31], ["x", 3], [True, 3], [1.0], {"a": 1})
    ]
    for bad in [*forged, "not base64!", "A" * 5000]:
        with pytest.raises(CatalogError, match="cursor: not a cursor this API returned"):
            cursor.decode(bad, float)


def test_filters_compile_on_both_dialects_and_name_every_bad_one() -> None:
    conds, errors = conditions({"min_apex_height": "2.5", "feasible": "true", "status": "timeout",
                                "min_row_spacing": "0.3"})
    assert errors == [] and len(conds) == 5  # the solver version, then one per filter
    for dialect in (sqlite.dialect(), postgresql.dialect()):
        sql = " ".join(str(c.compile(dialect=dialect)) for c in conds)
        assert "apex_height >=" in sql and "results.status =" in sql
    _, errors = conditions({"min_apex_height": "nan", "colour": "red", "sweep": "0", "max_row_spacing": "x"})
    fields = sorted(f for f, _ in errors)
    assert fields == ["colour", "max_row_spacing", "min_apex_height", "sweep"], errors
    assert any("unknown filter; metrics:" in m for _, m in errors)


def _app() -> FastAPI:
    app = FastAPI()
    install(app)

    @app.get("/api/read")
    def read() -> None:
        raise CatalogError([("min_apex_height", "must be a finite number"), ("design.rows", "at most 12")])

    @app.post("/api/write")
    def write() -> None:
        raise QuotaExceeded([("quota", "this key has 3 designs waiting")])

    @app.post("/api/bad")
    def bad() -> None:
        raise CatalogError([("budget", "at most 2000 evaluations")])

    @app.post("/api/echo")
    def echo(body: dict[str, float]) -> dict[str, float]:
        return body

    return app


def test_store_errors_become_422_and_429_naming_the_field() -> None:
    client = TestClient(_app())
    r = client.get("/api/read")
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    assert r.json() == {  # RFC 9457: type, title, status, detail, instance; the field list kept under errors
        "type": "/problems/invalid-input", "title": "Invalid input", "status": 422, "instance": "/api/read",
        "detail": "2 fields are invalid: query.min_apex_height: must be a finite number; query.design.rows: at "
                  "most 12",
        "errors": [{"loc": ["query", "min_apex_height"], "msg": "must be a finite number", "type": "value_error"},
                   {"loc": ["query", "design", "rows"], "msg": "at most 12", "type": "value_error"}]}
    r = client.post("/api/bad")
    assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "budget"]
    r = client.post("/api/write")
    assert r.status_code == 429 and r.headers["retry-after"] == "60"
    assert r.json()["type"] == "/problems/quota-exceeded" and r.json()["detail"] == "this key has 3 designs waiting"
    assert r.json()["errors"][0] == {"loc": ["body", "quota"], "msg": "this key has 3 designs waiting",
                                     "type": "quota"}
    r = client.get("/api/nowhere")  # routing's own 404, the same shape
    assert r.status_code == 404 and r.json() == {"type": "about:blank", "title": "Not Found", "status": 404,
                                                 "detail": "Not Found", "instance": "/api/nowhere"}


def test_the_guard_refuses_keyless_writes_large_bodies_and_nan() -> None:
    client = TestClient(Guard(_app(), max_body_bytes=64))
    assert client.post("/api/echo", json={"a": 1.0}).status_code == 401
    key = {"X-API-Key": "anything"}  # the guard checks presence; the routes check the key
    assert client.post("/api/echo", json={"a": 1.0}, headers=key).json() == {"a": 1.0}
    assert client.post("/api/echo", content=b'{"a": ' + b"1" * 100 + b"}", headers=key).status_code == 413
    r = client.post("/api/echo", content=b'{"a": NaN}', headers={**key, "Content-Type": "application/json"})
    assert r.status_code == 422 and "NaN" in r.json()["detail"] and r.json()["errors"][0]["loc"] == ["body"]
    assert r.headers["content-type"] == "application/problem+json" and r.json()["instance"] == "/api/echo"
    assert client.get("/api/read").headers["x-frame-options"] == "DENY"


def _priority_after_check_init(out: object) -> None:
    import os

    from service.export.knitcheck import _init

    before = os.getpriority(os.PRIO_PROCESS, 0)
    _init()
    out.put(os.getpriority(os.PRIO_PROCESS, 0) - before)  # type: ignore[attr-defined]


def test_the_knitout_checks_interpreter_processes_run_below_their_worker() -> None:
    """A check's interpreter process lowers its own priority by CHECK_NICE as it starts (a hostile key's
    checked exports cannot take the CPU from the API's requests)."""
    import multiprocessing as mp
    import os

    from service.export.knitcheck import CHECK_NICE

    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    child = ctx.Process(target=_priority_after_check_init, args=(out,))
    child.start()
    child.join(60)
    assert out.get(timeout=10) == min(CHECK_NICE, 19 - os.getpriority(os.PRIO_PROCESS, 0))
