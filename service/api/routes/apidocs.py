"""The API's documentation pages, ``/docs`` (Swagger UI) and ``/redoc`` (ReDoc), under the server's own
Content-Security-Policy: their scripts and styles are the npm packages ``swagger-ui-dist`` and ``redoc``
installed beside the dashboard (``service/dashboard/package.json``) and served from ``/vendor``, and the
pages carry no inline script (FastAPI's own pages load a CDN and run inline code, which the policy blocks).
Without those packages (an installed wheel, no npm) the pages say how to get them and link the schema."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse, HTMLResponse

from service.api.routes.dashboard import CACHE, PAGE

router = APIRouter(include_in_schema=False)
MODULES = PAGE / "node_modules"
SWAGGER = {"swagger-ui.css": "text/css", "swagger-ui-bundle.js": "text/javascript"}
REDOC = "redoc/bundles/redoc.standalone.js"

_MISSING = ("<p>The documentation pages' scripts are npm packages that are not installed here: run "
            "<code>make dashboard</code>. The schema itself is at <a href=\"/openapi.json\">/openapi.json</a>.</p>")


def _page(title: str, head: str, body: str) -> HTMLResponse:
    return HTMLResponse(f"<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{title}</title>"
                        f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">{head}</head>"
                        f"<body>{body}</body></html>")


@router.get("/docs")
def swagger_ui() -> HTMLResponse:
    if not (MODULES / "swagger-ui-dist" / "swagger-ui-bundle.js").is_file():
        return _page("knitshell API", "", "<h1>knitshell API</h1>" + _MISSING)
    return _page("knitshell API (Swagger UI)", '<link rel="stylesheet" href="/vendor/swagger-ui/swagger-ui.css">',
                 '<div id="swagger-ui"></div><script src="/vendor/swagger-ui/swagger-ui-bundle.js"></script>'
                 '<script src="/vendor/docs-init.js"></script>')


@router.get("/redoc")
def redoc() -> HTMLResponse:
    if not (MODULES / REDOC).is_file():
        return _page("knitshell API", "", "<h1>knitshell API</h1>" + _MISSING)
    return _page("knitshell API (ReDoc)", "", '<redoc spec-url="/openapi.json"></redoc>'
                                               '<script src="/vendor/redoc.standalone.js"></script>')


@router.get("/vendor/swagger-ui/{name}")
def swagger_asset(name: str) -> FileResponse:
    path = MODULES / "swagger-ui-dist" / name
    if name not in SWAGGER or not path.is_file():
        raise HTTPException(404, "not a Swagger UI file here (run `make dashboard`)")
    return FileResponse(path, media_type=SWAGGER[name], headers=CACHE)


@router.get("/vendor/redoc.standalone.js")
def redoc_bundle() -> FileResponse:
    if not (MODULES / REDOC).is_file():
        raise HTTPException(404, "ReDoc is not installed here (run `make dashboard`)")
    return FileResponse(MODULES / REDOC, media_type="text/javascript", headers=CACHE)


@router.get("/vendor/docs-init.js")
def docs_init() -> FileResponse:
    return FileResponse(PAGE / "docs-init.js", media_type="text/javascript", headers=CACHE)


@router.get("/problems/{name}")
def problem_type(name: str) -> HTMLResponse:
    """What a problem type means (RFC 9457 3.1.1: a type URI, dereferenced, documents the problem)."""
    from html import escape

    from service.api.errors import TYPES

    if name not in TYPES:
        raise HTTPException(404, f"no problem type {name!r}; types: {', '.join(TYPES)}")
    title, text = TYPES[name]
    return _page(f"knitshell: {escape(title)}", "", f"<h1>{escape(title)}</h1><p>{escape(text)}</p>"
                                                     f"<p>Problem type <code>/problems/{escape(name)}</code> of the "
                                                     f"<a href=\"/docs\">knitshell API</a>.</p>")
