"""The dashboard in a real browser: Debian's chromium driven by Playwright against the real API
(uvicorn) on a seeded SQLite catalog. Brushing an axis filters on the server and the table shows
exactly the shells the API returns for that filter; the URL holds the state; a shell's page
renders its 3D form and stitch map. Screenshots land in test-artifacts/."""

from __future__ import annotations

import shutil
from urllib.parse import parse_qsl

import httpx
import pytest

from service.store.migrate import upgrade
from tests.support.processes import ROOT, env_for, start_api, stop
from tests.support.seed import seed_catalog

ARTIFACTS = ROOT / "test-artifacts"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--no-first-run"]


@pytest.fixture(scope="module")
def catalog(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("dash")
    url = f"sqlite:///{tmp / 'catalog.db'}"
    upgrade(url)
    real = seed_catalog(url, 400, real=1)
    return url, real[0], tmp


@pytest.fixture(scope="module")
def site(catalog):
    url, real, tmp = catalog
    api, base = start_api(env_for(url), tmp / "api.log")
    yield base, real
    stop(api)


@pytest.fixture(scope="module")
def worker(catalog):
    """A worker process on the site's catalog (knit exports are queued work), and an API key."""
    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    from service.store.auth import create_key
    from tests.support.processes import start

    url, _, tmp = catalog
    engine = create_engine(url)
    with Session(engine) as s:
        key = create_key(s, "dashboard")
        s.commit()
    engine.dispose()
    proc = start(["worker"], env_for(url), tmp / "worker.log")
    yield key
    stop(proc)


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium")
    assert chromium, "Debian's chromium is missing: `apt-get install chromium` (make test installs it)"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium, args=ARGS)
        yield b
        b.close()


SHOWS_THE_URLS_FILTER = """() => {
  const range = new URLSearchParams(location.hash.slice(1)).get("f.apex_height");
  if (!range) return false;
  const [lo, hi] = range.split(":");
  const shown = new URLSearchParams(window.knitshell.lastQuery || "");
  return shown.get("min_apex_height") === lo && shown.get("max_apex_height") === hi;
}"""


def _filters_from_hash(url: str) -> dict[str, str]:
    fragment = url.split("#", 1)[1] if "#" in url else ""
    out = {}
    for k, v in parse_qsl(fragment):
        if k.startswith("f."):
            lo, hi = v.split(":")
            out["min_" + k[2:]], out["max_" + k[2:]] = lo, hi
    return out


def test_brushing_filters_the_table_exactly_as_the_api(site, browser) -> None:
    base, _ = site
    ARTIFACTS.mkdir(exist_ok=True)
    page = browser.new_page(viewport={"width": 1400, "height": 1500})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    # the server's content security policy must not block anything the page does
    page.on("console", lambda m: errors.append(m.text) if "Content Security Policy" in m.text else None)
    page.goto(base + "/")
    page.wait_for_function("window.knitshell && window.knitshell.ready", timeout=60_000)
    assert page.locator("#parcoords canvas").count() >= 1  # ECharts drew the parallel coordinates
    assert page.locator("#scatter .gl-canvas").count() >= 1  # plotly's WebGL scatter
    before = page.evaluate("window.knitshell.renders")
    # brush the first axis (apex_height) with the mouse, from 30 % to 70 % of its height
    axis = page.evaluate("window.knitshell.parcoordsAxis(0)")
    height = axis["bottom"] - axis["top"]
    page.mouse.move(axis["x"], axis["top"] + 0.3 * height)
    page.mouse.down()
    page.mouse.move(axis["x"], axis["top"] + 0.7 * height, steps=8)
    page.mouse.up()
    page.wait_for_function(f"window.knitshell.renders > {before}", timeout=30_000)
    # the brush fired a query at each step of the move: wait for the table's answer to the last one
    page.wait_for_function(SHOWS_THE_URLS_FILTER, timeout=30_000)
    filters = _filters_from_hash(page.url)
    assert set(filters) == {"min_apex_height", "max_apex_height"}
    lo, hi = float(filters["min_apex_height"]), float(filters["max_apex_height"])
    assert 0.1 < lo < hi < 0.46
    shown = page.evaluate("window.knitshell.tableIds")
    expected = httpx.get(base + "/api/v1/shells", params={**filters, "sort": "id", "limit": 50,
                                                          "fields": "apex_height"}).json()["items"]
    assert shown == [i["id"] for i in expected] and shown
    assert all(lo <= i["apex_height"] <= hi for i in expected)
    page.screenshot(path=str(ARTIFACTS / "explorer.png"), full_page=True)
    # the URL is the state: a fresh page on it shows the same table
    other = browser.new_page(viewport={"width": 1400, "height": 1500})
    other.goto(page.url)
    other.wait_for_function("window.knitshell && window.knitshell.ready", timeout=60_000)
    assert other.evaluate("window.knitshell.tableIds") == shown
    assert not errors


def test_shell_page_renders_form_and_stitch_map(site, browser) -> None:
    base, real = site
    page = browser.new_page(viewport={"width": 1400, "height": 1400})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    # the server's content security policy must not block anything the page does
    page.on("console", lambda m: errors.append(m.text) if "Content Security Policy" in m.text else None)
    page.goto(f"{base}/#shell={real}")
    page.wait_for_selector("#form3d canvas", timeout=60_000)  # WebGL scene of the form
    page.wait_for_function("document.getElementById('stitchmap').complete && "
                           "document.getElementById('stitchmap').naturalWidth > 0", timeout=60_000)
    width = page.evaluate("document.getElementById('stitchmap').naturalWidth")
    png = httpx.get(f"{base}/api/v1/shells/{real}/export", params={"format": "stitchmap", "section": "petal-1",
                                                                    "validate": "false"})
    from io import BytesIO

    from PIL import Image

    assert width == Image.open(BytesIO(png.content)).size[0]
    rows = page.locator("#shell-metrics tr").count()
    metrics = httpx.get(f"{base}/api/v1/shells/{real}").json()["metrics"]
    assert rows == len([k for k in metrics if k != "reasons"])
    assert page.locator("#shell-actions a").count() == 10  # every export format
    assert metrics["verdict"] in ("form only", "infeasible")  # the sketch model's shell: never "feasible"
    assert page.locator("#shell-title").inner_text().startswith(f"Shell {real}: {metrics['verdict']}, apex")
    page.screenshot(path=str(ARTIFACTS / "shell.png"), full_page=True)
    assert not errors


def test_a_knit_export_downloads_from_the_shell_page_through_the_queue(site, browser, worker) -> None:
    """The shell page's manifest link with a key: the export is queued (202), the page polls it
    while a worker computes it, then saves the file the API serves."""
    base, real = site
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(f"{base}/#shell={real}")
    page.wait_for_selector("#shell-actions a", timeout=60_000)
    page.fill("#api-key", worker)
    with page.expect_download(timeout=120_000) as info:
        page.locator("#shell-actions a", has_text="manifest").click()
    path = info.value.path()
    import json

    manifest = json.loads(open(path).read())
    served = httpx.get(f"{base}/api/v1/shells/{real}/export", params={"format": "manifest", "validate": "false"},
                       headers={"X-API-Key": worker})
    assert served.status_code == 200 and manifest == served.json()  # the cached file, as the page saved it
    assert info.value.suggested_filename == "manifest.json" and not errors


def test_sample_thins_by_id_and_reads_parameters(site) -> None:
    base, _ = site
    r = httpx.get(base + "/api/v1/shells/sample", params={"fields": "apex_height,upward_bias", "limit": 100})
    s = r.json()
    assert r.status_code == 200 and s["total"] == 401 and s["sampled"] and s["step"] == 5
    assert len(s["columns"]["id"]) <= 100 and all(i % 5 == 0 for i in s["columns"]["id"])
    assert all(v is not None for v in s["columns"]["upward_bias"])  # a design parameter, from the JSON
    full = httpx.get(base + "/api/v1/shells/sample", params={"fields": "apex_height", "limit": 1000,
                                                             "min_apex_height": 0.3}).json()
    assert not full["sampled"] and all(v >= 0.3 for v in full["columns"]["apex_height"])
    assert httpx.get(base + "/api/v1/shells/sample", params={"fields": "colour"}).status_code == 422
    # the table's fields may name design parameters too, read from each shell's stored design
    items = httpx.get(base + "/api/v1/shells", params={"fields": "apex_height,upward_bias", "limit": 5,
                                                       "sort": "apex_height", "order": "desc"}).json()["items"]
    for item in items:
        assert set(item) == {"id", "apex_height", "upward_bias"}
        shell = httpx.get(f"{base}/api/v1/shells/{item['id']}").json()
        assert item["upward_bias"] == shell["design"]["upward_bias"]
    bad = httpx.get(base + "/api/v1/shells", params={"fields": "apex_height,colour"})
    assert bad.status_code == 422 and "colour" in bad.text and "upward_bias" in bad.text


def test_compare_and_writes_ask_for_the_key(site, browser) -> None:
    base, _ = site
    page = browser.new_page(viewport={"width": 1400, "height": 1400})
    page.goto(base + "/")
    page.wait_for_function("window.knitshell && window.knitshell.ready", timeout=60_000)
    boxes = page.locator("#shells tbody input[type=checkbox]")
    boxes.nth(0).check()
    boxes.nth(1).check()
    assert page.locator("#compare-count").inner_text() == "2"
    page.click("#nav-compare")
    page.wait_for_function("document.querySelectorAll('#compare-grid > div').length === 2", timeout=60_000)
    assert "compare=" in page.url
    page.click("#nav-explore")
    page.click("#runs details summary")  # the new-sweep form
    page.click("#sweep-form button")
    assert "API key" in page.locator("#sweep-form .form-msg").inner_text()
    page.screenshot(path=str(ARTIFACTS / "compare-and-runs.png"), full_page=True)


def test_plotting_libraries_come_from_the_installed_packages(site) -> None:
    import json

    from service.api.routes.dashboard import PAGE, plotly_js

    base, _ = site
    pins = json.loads((PAGE / "package.json").read_text())["dependencies"]
    full = plotly_js().stat().st_size
    for name in ("gl2d", "gl3d"):
        r = httpx.get(f"{base}/vendor/plotly-{name}.min.js")
        assert r.status_code == 200 and "javascript" in r.headers["content-type"]
        # the pinned partial bundle, as its banner says
        assert f"plotly.js ({name} - minified) v{pins[f'plotly.js-{name}-dist-min']}" in r.text[:400]
        assert len(r.content) < full / 2
    r = httpx.get(f"{base}/vendor/echarts.min.js")
    assert r.status_code == 200 and len(r.content) > 500_000
    assert pins["echarts"] == json.loads((PAGE / "node_modules/echarts/package.json").read_text())["version"]
    assert httpx.get(f"{base}/vendor/plotly-gl9d.min.js").status_code == 404
    page = httpx.get(base + "/").text + httpx.get(base + "/static/app.js").text
    assert "http://" not in page and "https://" not in page  # nothing from the internet


def test_the_api_documentation_renders_under_the_servers_own_policy(site, browser) -> None:
    """/docs (Swagger UI) and /redoc (ReDoc) draw every route of the schema from the project's own files:
    nothing loads from outside the server, and the Content-Security-Policy blocks nothing the pages need. (ReDoc
    always tries its maker's logo from their CDN beside "API docs by Redocly"; the policy blocks it, and the
    page hides the image when it fails: the one blocked load allowed.)"""
    attribution = "https://cdn.redoc.ly/redoc/logo-mini.svg"
    base, _ = site
    schema = httpx.get(base + "/openapi.json").json()
    routes = sum(len(ops) for ops in schema["paths"].values())
    for path, ready in (("/docs", "document.querySelectorAll('.opblock').length"),
                        ("/redoc", "document.querySelectorAll('[data-section-id^=\"operation/\"]').length")):
        page = browser.new_page(viewport={"width": 1280, "height": 800})
        errors: list[str] = []
        foreign: list[str] = []
        page.on("pageerror", lambda e, errors=errors: errors.append(str(e)))
        page.on("console", lambda m, errors=errors: errors.append(m.text) if "Content Security Policy" in m.text
                else None)
        ours = (base, "data:", "blob:")
        page.on("request", lambda r, foreign=foreign, ours=ours: foreign.append(r.url)
                if not r.url.startswith(ours) else None)
        page.goto(base + path)
        page.wait_for_function(f"{ready} >= {routes}", timeout=60_000)
        assert page.evaluate(ready) >= routes, path
        errors = [e for e in errors if attribution not in e]
        foreign = [u for u in foreign if u != attribution]
        assert not errors and not foreign, (path, errors[:3], foreign[:3])
        page.screenshot(path=str(ARTIFACTS / f"apidocs{path.replace('/', '-')}.png"))
        page.close()


OVERFLOW = """() => {
  // the page scrolls down, never sideways; every box of interest ends inside the window
  const w = document.documentElement.clientWidth;
  const wide = [...document.querySelectorAll("header, section:not([hidden]) .plot, section:not([hidden]) .table-wrap, "
    + "section:not([hidden]) canvas, section:not([hidden]) img, #compare-grid > div")]
    .filter((e) => e.getClientRects().length && e.getBoundingClientRect().right > w + 1)
    .map((e) => `${e.tagName}#${e.id || e.parentElement.id}: ${Math.round(e.getBoundingClientRect().right)}`);
  return {scroll: document.documentElement.scrollWidth, width: w, wide};
}"""


def _fits(page) -> None:  # noqa: ANN001
    got = page.evaluate(OVERFLOW)
    assert got["scroll"] <= got["width"] and not got["wide"], got


def test_the_dashboard_fits_a_1280_by_800_window(site, browser) -> None:
    """At 1280 x 800 (a laptop) nothing overflows sideways, on the explorer, a shell's page and the compare view;
    the default axes are metrics that vary in the catalog; the axes picker groups them by stage and searches
    them; each table row has the shell's thumbnail; the compare view's 3D plots lie inside their cells."""
    base, real = site
    page = browser.new_page(viewport={"width": 1280, "height": 800})
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    page.wait_for_function("window.knitshell && window.knitshell.ready", timeout=60_000)
    _fits(page)
    varying = httpx.get(base + "/api/v1/fields", params={"varying": "true"}).json()["varying"]
    dims = page.evaluate("window.knitshell.dims()")
    assert dims and set(dims) <= set(varying["metrics"]), (dims, varying)
    assert "n_struts" not in varying["metrics"]  # one value (or none) in every shell: no axis
    assert page.locator("#parcoords canvas").first.bounding_box()["width"] <= 1280

    page.click("#axes-picker summary")
    legends = page.locator("#dims legend").all_inner_texts()
    assert legends[0] == "design parameters" and "form metrics" in legends and "fabrication metrics" in legends
    checked = page.locator("#dims input:checked").evaluate_all("(b) => b.map((x) => x.value)")
    assert sorted(checked) == sorted(dims) and page.locator("#dims-count").inner_text() == str(len(dims))
    page.fill("#dim-search", "curv")
    shown = [t for t in page.locator("#dims label:visible").all_inner_texts()]
    assert len(shown) >= 2 and all("curv" in t for t in shown), shown
    _fits(page)  # the open picker floats over the page: no wider
    page.fill("#dim-search", "")
    page.click("#axes-picker summary")

    page.locator("#shells").scroll_into_view_if_needed()
    page.wait_for_function("[...document.querySelectorAll('#shells td.thumb img')].slice(0, 5).every("
                           "(i) => i.complete && i.naturalWidth > 0)", timeout=30_000)
    first = page.locator("#shells td.thumb img").first
    assert first.get_attribute("src").endswith("/thumbnail.svg") and first.bounding_box()["width"] == 64
    _fits(page)
    page.screenshot(path=str(ARTIFACTS / "explorer-1280.png"))

    page.goto(f"{base}/#shell={real}")
    page.wait_for_selector("#form3d canvas", timeout=60_000)
    page.wait_for_function("document.getElementById('stitchmap').naturalWidth > 0", timeout=60_000)
    _fits(page)
    page.screenshot(path=str(ARTIFACTS / "shell-1280.png"), full_page=True)

    ids = page.evaluate("fetch('/api/v1/shells?limit=3').then((r) => r.json()).then((p) => p.items.map((i) => i.id))")
    other = next(i for i in ids if i != real)
    page.goto(f"{base}/#view=compare&compare={real},{other}")
    page.wait_for_function("document.querySelectorAll('#compare-grid > div').length === 2", timeout=60_000)
    page.wait_for_selector("#compare-grid canvas", timeout=60_000)
    page.wait_for_timeout(500)  # plotly's responsive resize after the first frame
    cells = page.locator("#compare-grid > div")
    for k in range(cells.count()):
        cell = cells.nth(k).bounding_box()
        for canvas in cells.nth(k).locator("canvas").all():
            box = canvas.bounding_box()
            if box and box["width"] > 0:
                assert box["x"] >= cell["x"] - 1 and box["x"] + box["width"] <= cell["x"] + cell["width"] + 1, \
                    (k, box, cell)
    _fits(page)
    page.screenshot(path=str(ARTIFACTS / "compare-1280.png"), full_page=True)
    assert not errors
