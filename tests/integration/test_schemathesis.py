"""Every operation fuzzed from the OpenAPI document (schemathesis): no input makes a server error,
and every response matches the schema its route declares."""

from __future__ import annotations

import tempfile
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import content_type_conformance, response_schema_conformance
from sqlalchemy.orm import Session

from service.api.main import create_app
from service.store.auth import create_key
from service.store.migrate import upgrade
from service.store.settings import Settings

_DIR = Path(tempfile.mkdtemp(prefix="knitshell-fuzz-"))
_URL = f"sqlite:///{_DIR / 'fuzz.db'}"
upgrade(_URL)
APP = create_app(Settings(database_url=_URL, max_sweep_points=8))
with Session(APP.state.engine) as _s:
    KEY = create_key(_s, "fuzz")
    _s.commit()

schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
def test_no_input_makes_a_server_error(case) -> None:
    for headers in ({"X-API-Key": KEY}, {}):
        response = case.call(headers=headers)
        assert response.status_code < 500, (case.method, case.path, response.status_code, response.text[:500])
        case.validate_response(response, checks=[response_schema_conformance, content_type_conformance])
