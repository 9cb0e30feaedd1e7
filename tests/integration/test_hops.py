"""Grasshopper's Hops components (service/api/routes/hops.py) through the real server and a worker process,
asked what Hops asks: GET a component's metadata, then POST the solve request Hops sends (its Resthopper
JSON: each input a data tree of ``{"type", "data"}`` items, the data JSON-encoded), and the answers decoded as
Hops decodes them (rhino3dm's ``CommonObject.Decode`` for geometry)."""

from __future__ import annotations

import json
import time
from typing import Any

import httpx
import pytest
import rhino3dm
from sqlalchemy.orm import Session

from service.api.main import create_app
from service.store.auth import create_key
from service.store.settings import Settings

TYPES = {str: "System.String", int: "System.Int32", float: "System.Double"}


def hops_request(pointer: str, **inputs: Any) -> dict[str, Any]:
    """A solve request as Hops writes it (one branch {0} per input, the value JSON-encoded in ``data``)."""
    return {"absolutetolerance": 0.001, "angletolerance": 1.0, "modelunits": "Meters", "algo": "",
            "pointer": pointer, "cachesolve": False, "recursionlevel": 0, "warnings": [], "errors": [],
            "values": [{"ParamName": name, "InnerTree": {"{0}": [{"type": TYPES[type(v)], "data": json.dumps(v)}]}}
                       for name, v in inputs.items()]}


def outputs(answer: dict[str, Any]) -> dict[str, list[Any]]:
    """Each output's items, decoded: geometry through rhino3dm, text and numbers from their JSON."""
    out = {}
    for value in answer["values"]:
        items = []
        for item in next(iter(value["InnerTree"].values())):
            data = json.loads(item["data"])
            items.append(rhino3dm.CommonObject.Decode(data) if item["type"].startswith("Rhino.Geometry") else data)
        out[value["ParamName"]] = items
    return out


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory):  # noqa: ANN201
    from service.store.migrate import upgrade
    from tests.support.processes import env_for, start, start_api, stop

    tmp = tmp_path_factory.mktemp("hops")
    url = f"sqlite:///{tmp / 'hops.db'}"
    upgrade(url)
    env = env_for(url, KNITSHELL_HOPS_WAIT_SECONDS="120")
    api, base = start_api(env, tmp / "api.log")
    worker = start(["worker"], env, tmp / "worker.log")
    engine = create_app(Settings(database_url=url)).state.engine
    with Session(engine) as s:
        key = create_key(s, "designer")
        reader = create_key(s, "viewer", scope="read")
        s.commit()
    engine.dispose()
    try:
        yield base, key, reader
    finally:
        stop(worker)
        stop(api)


def test_hops_lists_the_components_and_their_inputs(server) -> None:
    base, _, _ = server
    listed = httpx.get(f"{base}/hops").json()
    assert sorted(c["Uri"] for c in listed) == ["/hops/evaluate", "/hops/export", "/hops/preview"]
    meta = httpx.get(f"{base}/hops/evaluate").json()
    assert meta["Name"] == "knitshell evaluate" and meta["Category"] == "knitshell"
    assert [(p["Name"], p["ParamType"]) for p in meta["Inputs"]] == [
        ("Preset", "Text"), ("Petals", "Integer"), ("Course stretch", "Number"), ("Wale stretch", "Number"),
        ("Overrides", "Text"), ("Key", "Text")]
    assert meta["Inputs"][0]["Default"] == "pavilion-2019-linear" and meta["Inputs"][0]["AtMost"] == 1
    assert [p["Name"] for p in meta["Outputs"]] == ["Membrane", "Struts", "Verdict", "Score card", "Shell", "Status"]
    assert httpx.get(f"{base}/hops/nothing").status_code == 404


def test_evaluate_queues_waits_and_answers_the_form_then_the_catalog_answers_without_a_key(server) -> None:
    base, key, _ = server
    ask = dict(Preset="study-1-10", Petals=0, **{"Course stretch": 0.0, "Wale stretch": 1.9},
               Overrides='{"upward_bias": 0.02}')
    refused = httpx.post(f"{base}/hops/evaluate", json=hops_request(f"{base}/hops/evaluate", **ask, Key=""))
    assert refused.status_code == 422 and "API key" in refused.json()["errors"][0], refused.text
    t0 = time.monotonic()
    r = httpx.post(f"{base}/hops/evaluate", json=hops_request(f"{base}/hops/evaluate", **ask, Key=key), timeout=150)
    assert r.status_code == 200, r.text
    got = outputs(r.json())
    assert got["Status"] == ["done"], got["Status"]
    shell_id = got["Shell"][0]
    shell = httpx.get(f"{base}/api/v1/shells/{shell_id}").json()  # the catalog's own record of it
    assert shell["design"]["wale_stretch"] == 1.9 and shell["design"]["upward_bias"] == 0.02
    form = shell["form"]
    mesh, = got["Membrane"]
    assert isinstance(mesh, rhino3dm.Mesh) and len(mesh.Vertices) == len(form["nodes"]) and len(mesh.Faces) > 0
    struts = got["Struts"]
    assert len(struts) == len(form["struts"]) == shell["metrics"]["n_struts"]
    first = form["struts"][0]
    start, end = struts[0].PointAtStart, struts[0].PointAtEnd
    assert [start.X, start.Y, start.Z] == pytest.approx(form["nodes"][first["i"]], abs=1e-9)
    assert [end.X, end.Y, end.Z] == pytest.approx(form["nodes"][first["j"]], abs=1e-9)
    assert got["Verdict"] == [shell["metrics"]["verdict"]]
    assert json.loads(got["Score card"][0])["apex_height"] == shell["metrics"]["apex_height"]
    took = time.monotonic() - t0

    again = httpx.post(f"{base}/hops/evaluate", json=hops_request(f"{base}/hops/evaluate", **ask, Key=""))
    assert again.status_code == 200 and outputs(again.json())["Shell"] == [shell_id], (again.text, took)

    # the older solve route, pointed at the preview component
    legacy = httpx.post(f"{base}/hops/solve", json=hops_request(f"{base}/hops/preview", Shell=shell_id))
    assert legacy.status_code == 200 and outputs(legacy.json())["Verdict"] == got["Verdict"], legacy.text


def test_refused_inputs_name_the_field_and_its_limit(server) -> None:
    base, key, reader = server

    def ask(**inputs: Any) -> httpx.Response:
        full = {"Preset": "study-1-10", "Petals": 0, "Course stretch": 0.0, "Wale stretch": 0.0, "Overrides": "{}",
                "Key": key, **inputs}
        return httpx.post(f"{base}/hops/evaluate", json=hops_request(f"{base}/hops/evaluate", **full))

    for inputs, words in [({"Preset": "dome"}, ["unknown preset 'dome'", "pavilion-2019"]),
                          ({"Petals": 40}, ["n_petals", "8"]),
                          ({"Overrides": "{rows: 2"}, ["Overrides: not JSON"]),
                          ({"Overrides": '{"rows": 99}'}, ["rows", "30"]),
                          ({"Key": reader, "Wale stretch": 2.05}, ["scope is read"])]:
        r = ask(**inputs)
        assert r.status_code == 422 and all(w in r.json()["errors"][0] for w in words), (inputs, r.text)
    bad = httpx.post(f"{base}/hops/evaluate", content=b"{not json")
    assert bad.status_code == 422 and bad.json()["errors"]
    missing = httpx.post(f"{base}/hops/preview", json=hops_request(f"{base}/hops/preview", Shell=999999))
    assert missing.status_code == 422 and "no shell 999999" in missing.json()["errors"][0]


def test_export_queues_a_knit_export_and_hands_back_its_download(server) -> None:
    base, key, _ = server
    listed = httpx.get(f"{base}/api/v1/shells", params={"limit": 1}).json()["items"]
    if not listed:  # this module's evaluate test stores one; run alone, store one here
        httpx.post(f"{base}/hops/evaluate", timeout=150, json=hops_request(
            f"{base}/hops/evaluate", Preset="study-1-10", Petals=0, **{"Course stretch": 0.0, "Wale stretch": 0.0},
            Overrides="{}", Key=key))
        listed = httpx.get(f"{base}/api/v1/shells", params={"limit": 1}).json()["items"]
    shell_id = listed[0]["id"]
    request = hops_request(f"{base}/hops/export", Shell=shell_id, Format="assembly", Key=key)
    deadline = time.monotonic() + 120
    while True:
        r = httpx.post(f"{base}/hops/export", json=request)
        assert r.status_code == 200, r.text
        got = outputs(r.json())
        if got["Download"] != [""] or time.monotonic() > deadline:
            break
        assert got["Status"][0].startswith(("queued", "running")), got
        time.sleep(0.5)
    assert got["Status"][0].startswith("done"), got
    url, = got["Download"]
    file = httpx.get(url, headers={"X-API-Key": key})
    assert file.status_code == 200 and file.content[:2] == b"PK"
    wrong = httpx.post(f"{base}/hops/export", json=hops_request(f"{base}/hops/export", Shell=shell_id,
                                                                Format="dxf", Key=key))
    assert wrong.status_code == 422 and "dxf" in wrong.json()["errors"][0]
