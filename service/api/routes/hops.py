"""Grasshopper's Hops components, served beside the API under ``/hops`` (the ``ghhops-server`` package's
component registry and its JSON, its solve requests parsed and answered by it; FastAPI only routes them).

In Grasshopper, a Hops component pointed at ``http://HOST:8000/hops/evaluate`` (or ``/preview``,
``/export``) asks ``GET`` for its inputs and outputs, then ``POST``s the inputs' data trees each solve:

- **evaluate**: a preset and its main parameters (petals, course and wale stretch; 0 keeps the preset's), any
  other parameter as JSON overrides, and an API key: the form-found shell's membrane (a mesh), struts
  (lines), verdict and score card (JSON), its catalog id and the job's status. A design the catalog holds
  answers at once, without a key; another one is queued for the workers under the key (its quota, its
  turn) and waited for up to ``hops_wait_seconds``; past that the answer says "queued" and a recompute
  fetches it.
- **preview**: a catalog shell's membrane, struts, verdict and score card, by id.
- **export**: queue a knit export of a catalog shell (the API's ``POST /api/v1/shells/{id}/exports``): its
  status and, once done, the URL to download it with the key.

The key may also come as an ``X-API-Key`` header or a ``key`` query parameter of the component's URL. A
refused input (an unknown preset, a parameter out of its limits, a missing or read-only key for new work)
is a 422 whose ``errors`` Hops shows on the component. Geometry is in metres (Hops converts to the
document's units only if told; set the Rhino document to metres)."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Any

import ghhops_server as hs
import ghhops_server.params as hops_params
import numpy as np
from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool

from service import store
from service.api.deps import writing
from service.store.settings import Settings

__all__ = ["HOPS", "router"]

PREFIX = "/hops"
POLL_SECONDS = 0.25


class Refused(Exception):
    """An input the component refuses, in a sentence Hops shows."""


class _Registry(hs.HopsDefault):  # type: ignore[misc]
    """ghhops' component registry (its standalone server class; only its query and solve are used), with a
    refused input kept apart from a failure (ghhops answers both with a traceback)."""

    def _solve(self, comp: Any, inputs: list[Any]) -> Any:
        try:
            return comp.handler(*inputs)
        except Refused as exc:
            _call().refused = str(exc)
            raise


hops_params.pprint = lambda *_a, **_k: None  # ghhops prints every input it parses to stdout
hops_params._init_rhino3dm()  # what hs.Hops() does first: geometry through rhino3dm
hs.hlogger.setLevel("WARNING")
HOPS = _Registry()


@dataclass
class _Call:
    sessions: Any
    engine: Any
    settings: Settings
    header_key: str | None
    base_url: str
    refused: str | None = None


_CALL = threading.local()


def _call() -> _Call:
    call: _Call = _CALL.current
    return call


def _key(given: str, need: str) -> int:
    """The key's id for work that needs ``need`` scope (write), or Refused."""
    from service.store.auth import key_info

    call = _call()
    token = given.strip() or call.header_key
    with call.sessions() as session:
        info = key_info(session, token)
        session.commit()
    if info is None:
        raise Refused("a valid API key is needed for new work: give it in the Key input (knitshell apikey create)")
    if need == "write" and info[1] == "read":
        raise Refused("this key's scope is read: queuing work needs a write or admin key")
    return int(info[0])


def _geometry(shell: dict[str, Any]) -> tuple[Any, list[Any]]:
    """The stored form as a rhino3dm mesh (the membrane's triangles) and line curves (the struts)."""
    import rhino3dm

    from core.shell.cable_net import cable_net
    from core.shell.pattern import strut_pattern

    design = store.design_from_request(shell["design"], None, None)
    form = shell["form"] or {}
    nodes = np.asarray(form.get("nodes", []), dtype=float)
    mesh = rhino3dm.Mesh()
    if len(nodes):
        triangles = cable_net(strut_pattern(design), design).triangles
        for x, y, z in nodes:
            mesh.Vertices.Add(float(x), float(y), float(z))
        for a, b, c in triangles:
            if max(a, b, c) < len(nodes):
                mesh.Faces.AddFace(int(a), int(b), int(c))
        mesh.Normals.ComputeNormals()
    def point(k: int) -> Any:
        return rhino3dm.Point3d(*map(float, nodes[k]))

    lines = [rhino3dm.LineCurve(point(m["i"]), point(m["j"])) for m in form.get("struts", [])]
    return mesh, lines


def _shell_outputs(shell_id: int) -> tuple[Any, list[Any], str, str]:
    with _call().sessions() as session:
        shell = store.get_shell(session, shell_id)
    if shell is None or shell["design"] is None:
        raise Refused(f"no shell {shell_id} in the catalog")
    mesh, lines = _geometry(shell)
    metrics = shell["metrics"] or {}
    return mesh, lines, str(metrics.get("verdict") or "not evaluated"), json.dumps(metrics, sort_keys=True)


SHELL_OUTPUTS = [
    hs.HopsMesh("Membrane", "M", "the membrane of the form-found shell (m)"),
    hs.HopsCurve("Struts", "S", "the struts as lines (m), in strut order", access=hs.HopsParamAccess.LIST),
    hs.HopsString("Verdict", "V", "feasible, form only, infeasible or layout only"),
    hs.HopsString("Score card", "C", "every metric of the shell, as JSON"),
]


@HOPS.component(
    rule=f"{PREFIX}/evaluate", name="knitshell evaluate", nickname="KsEval",
    description="Form-find a knit tensegrity shell: a preset and its main parameters in; the membrane, struts, "
                "verdict and score card out (queued for knitshell's workers unless the catalog holds it)",
    category="knitshell", subcategory="Design",
    inputs=[
        hs.HopsString("Preset", "P", "a knitshell preset (knitshell presets)"),
        hs.HopsInteger("Petals", "N", "petals arrayed radially (0: the preset's)"),
        hs.HopsNumber("Course stretch", "Cs", "strut length over drawn length, course-wise (0: the preset's)"),
        hs.HopsNumber("Wale stretch", "Ws", "strut length over drawn length, wale-wise (0: the preset's)"),
        hs.HopsString("Overrides", "O", "any other design parameters as a JSON object"),
        hs.HopsString("Key", "K", "an API key (write scope) for designs the catalog does not hold yet"),
    ],
    outputs=[*SHELL_OUTPUTS, hs.HopsInteger("Shell", "Id", "the catalog id (0 while queued)"),
             hs.HopsString("Status", "St", "done, queued (recompute to fetch), failed: why")],
)
def evaluate(preset: str = "pavilion-2019-linear", petals: int = 0, course_stretch: float = 0.0,
             wale_stretch: float = 0.0, overrides: str = "{}", key: str = "") -> tuple[Any, ...]:
    call = _call()
    try:
        extra = json.loads(overrides or "{}")
    except json.JSONDecodeError as exc:
        raise Refused(f"Overrides: not JSON ({exc.msg} at character {exc.pos})") from None
    if not isinstance(extra, dict):
        raise Refused("Overrides: give a JSON object, for example {\"rows\": 6}")
    named = {"n_petals": petals, "course_stretch": course_stretch, "wale_stretch": wale_stretch}
    extra.update({k: v for k, v in named.items() if v})
    try:
        design = store.design_from_request(None, preset.strip(), extra)
    except store.CatalogError as exc:
        raise Refused("; ".join(f"{field}: {msg}" for field, msg in exc.errors)) from None
    params = design.model_dump(mode="json")
    with call.sessions() as session:
        found = store.find_shell(session, params)
    if found is None:
        key_id = _key(key, "write")
        with call.sessions() as session, writing(session):
            try:
                store.check_quota(session, key_id, 1, call.settings.max_waiting_per_key)
            except store.CatalogError as exc:
                raise Refused("; ".join(msg for _, msg in exc.errors)) from None
            job = store.submit_design(session, design, key_id)
            job_id = int(job.id)
        deadline = time.monotonic() + call.settings.hops_wait_seconds
        while True:
            with call.sessions() as session:
                status = store.job_status(session, job_id) or {}
                found = store.find_shell(session, params)
            if found is not None or status.get("status") in ("failed", "cancelled") or time.monotonic() >= deadline:
                break
            time.sleep(POLL_SECONDS)
        if found is None:
            state = status.get("status", "queued")
            why = f": {status['error']}" if status.get("error") else ""
            message = (f"{state}{why} (job {job_id})" if state in ("failed", "cancelled") else
                       f"{state}: job {job_id}, waited {call.settings.hops_wait_seconds:g} s; recompute to fetch it")
            return None, [], "not evaluated", "{}", 0, message
    mesh, lines, verdict, card = _shell_outputs(found)
    return mesh, lines, verdict, card, found, "done"


@HOPS.component(
    rule=f"{PREFIX}/preview", name="knitshell preview", nickname="KsShell",
    description="A shell of the knitshell catalog by id: its membrane, struts, verdict and score card",
    category="knitshell", subcategory="Catalog",
    inputs=[hs.HopsInteger("Shell", "Id", "the catalog id of a shell")],
    outputs=SHELL_OUTPUTS,
)
def preview(shell: int = 1) -> tuple[Any, ...]:
    return _shell_outputs(int(shell))


@HOPS.component(
    rule=f"{PREFIX}/export", name="knitshell export", nickname="KsExport",
    description="Queue a knit export of a catalog shell (zip, knitout, manifest, assembly, 3dm, ...): its status "
                "and, once done, the URL to download it with the key",
    category="knitshell", subcategory="Catalog",
    inputs=[hs.HopsInteger("Shell", "Id", "the catalog id of a shell"),
            hs.HopsString("Format", "F", "zip, knitout, stitchmap, manifest, assembly, obj, glb, 3dm, compas, "
                                         "speckle or dat"),
            hs.HopsString("Key", "K", "an API key (any scope)")],
    outputs=[hs.HopsString("Status", "St", "queued, running (with progress), done, failed: why"),
             hs.HopsString("Download", "D", "the file's URL once done (send the key as X-API-Key)")],
)
def export(shell: int = 1, format: str = "zip", key: str = "") -> tuple[str, str]:
    from pydantic import ValidationError

    from service.api.routes.exports import _options
    from service.api.schemas import ExportIn
    from service.store import exports

    call = _call()
    key_id = _key(key, "read")
    try:
        body = ExportIn(format=format.strip())  # type: ignore[arg-type]
    except ValidationError:
        raise Refused(f"Format: unknown {format!r}") from None
    with call.sessions() as session:
        try:
            options = _options(session, int(shell), body)
        except Exception as exc:  # the route's 404, 409 and 422, said as Hops says them
            raise Refused(str(getattr(exc, "detail", exc))) from None
        with writing(session):
            try:
                row = exports.request_export(session, int(shell), options, key_id, call.settings.max_exports_per_key)
            except store.CatalogError as exc:
                raise Refused("; ".join(msg for _, msg in exc.errors)) from None
            view = exports.export_view(row)
    state = view["status"] + (f" {round(100 * view['progress'])} % ({view['stage']})" if view["stage"] else "")
    if view["error"]:
        state += f": {view['error']}"
    return state, call.base_url + view["download"] if view["download"] else ""


def _solve_here(call: _Call, uri: str, payload: bytes) -> tuple[bool, str, str | None]:
    """Run a solve on this thread with its call context; (ok, answer, refused)."""
    _CALL.current = call
    try:
        ok, answer = HOPS.solve(uri=uri, payload=payload)
    finally:
        _CALL.current = None
    return ok, answer, call.refused


router = APIRouter(prefix=PREFIX, tags=["hops"], include_in_schema=False)


def _json(answer: str, status: int = 200) -> JSONResponse:
    return JSONResponse(json.loads(answer), status_code=status)


@router.get("")
@router.get("/")
def components() -> JSONResponse:
    """Every knitshell component's metadata (what Hops lists)."""
    ok, answer = HOPS.query(uri=PREFIX)
    return _json(answer)


@router.get("/{name}")
def component(name: str) -> JSONResponse:
    """One component's inputs and outputs (what a Hops component asks first)."""
    ok, answer = HOPS.query(uri=f"{PREFIX}/{name}")
    return _json(answer, 200 if ok and f"{PREFIX}/{name}" in HOPS._components else 404)


@router.post("/{name}")
async def solve(name: str, request: Request) -> JSONResponse:
    """A solve: the inputs' data trees in Hops' JSON, the outputs' back (``/hops/solve`` with a ``pointer`` is
    the older form of the same)."""
    from urllib.parse import urlparse

    payload = await request.body()
    uri = f"{PREFIX}/{name}"
    if name == "solve":
        try:
            pointer = str(json.loads(payload).get("pointer", ""))
        except (json.JSONDecodeError, AttributeError):
            return JSONResponse({"values": [], "errors": ["not a Hops solve request (JSON with values)"]}, 422)
        path = urlparse(pointer).path or pointer
        uri = path if path.startswith(PREFIX) else f"{PREFIX}/{path.lstrip('/')}"
    if uri not in HOPS._components:
        return JSONResponse({"values": [], "errors": [f"no knitshell component {uri}; components: "
                                                      + ", ".join(sorted(HOPS._components))]}, 404)
    try:
        json.loads(payload)
    except json.JSONDecodeError:
        return JSONResponse({"values": [], "errors": ["not a Hops solve request (JSON with values)"]}, 422)
    app = request.app
    call = _Call(app.state.sessions, app.state.engine, app.state.settings,
                 request.headers.get("x-api-key") or request.query_params.get("key"),
                 str(request.base_url).rstrip("/"))

    ok, answer, refused = await run_in_threadpool(_solve_here, call, uri, payload)
    if refused is not None:
        return JSONResponse({"values": [], "errors": [refused]}, 422)
    if not ok:  # ghhops' "Bad inputs" (a missing input) is the client's; a failure in a handler is ours
        failed = "Exception occured in handler" in answer
        return JSONResponse({**json.loads(answer), "values": []}, 500 if failed else 422)
    return _json(answer)
