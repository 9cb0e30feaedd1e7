"""Ask for the accuracy you need: a job names its membrane resolution, the
catalog stores the level, its node count and its error estimates and filters on them; a shell swept
coarse is exported fine, and the manifest says which level its form is and how far off it may be.
On SQLite and PostgreSQL, through the API and the worker's own functions."""

from __future__ import annotations

import io
import json
import zipfile

import pytest
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from core.shell.presets import PRESETS
from service.store.queue import claim, complete, enqueue
from tests.support.api import keyed_client
from workers.loop import work_next_export
from workers.task import run_design

# the weightless physical pavilion, form stage only: its 0.2 m level solves in seconds
COARSE = {**PRESETS["pavilion-2019"], "self_weight": False, "check_structure": False}


@pytest.fixture
def client(migrated: str):
    with keyed_client(migrated) as c:
        yield c
    c.app.state.engine.dispose()


def _store(client: TestClient, params: dict) -> dict:
    engine = client.app.state.engine
    with Session(engine) as s:
        enqueue(s, params)
        s.commit()
    (job_id, design_id), = claim(engine, "t", 1, 600.0)
    row = run_design(params)
    assert complete(engine, "t", job_id, design_id, row)
    return row


def test_a_job_at_a_resolution_level_is_stored_with_its_level_and_error(client: TestClient) -> None:
    from core.shell.design import Design

    params = Design.model_validate(COARSE).model_dump(mode="json")
    fine_params = Design.model_validate({**COARSE, "membrane_resolution": 0.2}).model_dump(mode="json")
    coarse = _store(client, params)
    fine = _store(client, fine_params)
    assert coarse["membrane_resolution"] is None and coarse["membrane_nodes"] == 180
    assert coarse["apex_height_error"] is None, "level 0 has no finer level to compare with"
    assert fine["membrane_resolution"] == 0.2 and fine["membrane_nodes"] > 500
    # two levels (0 and 0.2 m): the error estimate is their difference, stored with the result
    assert fine["apex_height_error"] == pytest.approx(abs(fine["apex_height"] - coarse["apex_height"]), rel=1e-9)
    levels = fine["metrics"]["resolution_levels"]
    assert [lv["membrane_resolution"] for lv in levels] == [None, 0.2], "nothing finer than asked for"
    page = client.get("/api/v1/shells", params={"min_membrane_nodes": 500})
    assert page.status_code == 200, page.text
    items = page.json()["items"]
    assert [i["membrane_resolution"] for i in items] == [0.2]
    assert items[0]["apex_height_error"] == pytest.approx(fine["apex_height_error"])
    both = client.get("/api/v1/shells", params={"max_apex_height_error": fine["apex_height_error"] * 2})
    assert len(both.json()["items"]) == 1, "a level-0 shell has no error estimate: it does not pass the filter"
    bad = client.get("/api/v1/shells", params={"max_apex_height_error": "a lot"})
    assert bad.status_code == 422 and "max_apex_height_error" in bad.text


def test_a_coarse_shell_is_exported_fine_and_the_manifest_says_so(client: TestClient) -> None:
    from core.shell.design import Design

    params = Design.model_validate(COARSE).model_dump(mode="json")
    _store(client, params)
    shell = client.get("/api/v1/shells").json()["items"][0]["id"]
    # asked for a level the design cannot have: 422 naming the option, nothing queued
    for value, words in ((0.001, "greater than or equal"), (0.006, "more than 60,000")):
        r = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "zip", "membrane_resolution": value})
        assert r.status_code == 422, r.text
        assert "membrane_resolution" in r.text and words in r.text
    r = client.post(f"/api/v1/shells/{shell}/exports",
                    json={"format": "zip", "validate": "false", "membrane_resolution": 0.2})
    assert r.status_code == 202, r.text
    assert work_next_export(client.app.state.engine, "w", client.app.state.settings)
    done = client.get(r.headers["Location"]).json()
    assert done["status"] == "done", done
    assert done["options"]["membrane_resolution"] == 0.2
    blob = client.get(f"/api/v1/exports/{done['id']}/download").content
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        manifest = json.loads(z.read("manifest.json"))
        obj = z.read("shell.obj").decode()
    form = manifest["form"]
    assert form["computed"] and form["membrane_resolution"] == 0.2 and form["status"] == "converged"
    assert form["errors"]["apex_height"] > 0
    vertices = sum(1 for line in obj.splitlines() if line.startswith("v "))
    assert vertices >= form["membrane_nodes"] > 500, "the geometry is the fine level's"
    # the same shell exported at its own level is another export, with level 0 in its manifest
    r0 = client.post(f"/api/v1/shells/{shell}/exports", json={"format": "manifest"})
    assert r0.status_code == 202 and r0.json()["id"] != done["id"]
