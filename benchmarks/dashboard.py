"""Dashboard at scale: with 100,000 shells in the catalog, time the first render of the explorer
and a filter change (a brush on an axis) in headless chromium, against the real API on SQLite.

``python -m benchmarks.dashboard [--shells 100000] [--repeat 3]`` writes
``benchmarks/results/dashboard.json`` and ``docs/dashboard-explorer.png`` (the screenshot) and
prints the times; the target is under 2 s for each. Not a timed test: measured, reported.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.report import publish, table
from service.store.migrate import upgrade
from tests.support.processes import env_for, start_api, stop
from tests.support.seed import seed_catalog

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--no-first-run"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shells", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'catalog.db'}"
        upgrade(url)
        t = time.perf_counter()
        seed_catalog(url, args.shells, real=1)
        seeded = time.perf_counter() - t
        api, base = start_api(env_for(url), Path(tmp) / "api.log")
        first, change = [], []
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=shutil.which("chromium"), args=ARGS)
                for k in range(args.repeat):
                    page = browser.new_page(viewport={"width": 1400, "height": 1500})
                    t = time.perf_counter()
                    page.goto(base + "/")
                    page.wait_for_function("window.knitshell && window.knitshell.ready", timeout=120_000)
                    first.append(time.perf_counter() - t)
                    before = page.evaluate("window.knitshell.renders")
                    axis = page.evaluate("window.knitshell.parcoordsAxis(0)")
                    height = axis["bottom"] - axis["top"]
                    page.mouse.move(axis["x"], axis["top"] + (0.2 + 0.05 * k) * height)
                    page.mouse.down()
                    page.mouse.move(axis["x"], axis["top"] + 0.6 * height, steps=5)
                    t = time.perf_counter()
                    page.mouse.up()
                    page.wait_for_function(f"window.knitshell.renders > {before}", timeout=120_000)
                    change.append(time.perf_counter() - t)
                    if k == 0:
                        page.screenshot(path=str(ROOT / "docs" / "dashboard-explorer.png"), full_page=False)
                    page.close()
                browser.close()
        finally:
            stop(api)
    out = {"shells": args.shells, "seed_seconds": seeded, "first_render_s": first, "filter_change_s": change,
           "first_render_median_s": statistics.median(first), "filter_change_median_s": statistics.median(change),
           "target_s": 2.0}
    (ROOT / "benchmarks" / "results").mkdir(parents=True, exist_ok=True)
    (ROOT / "benchmarks" / "results" / "dashboard.json").write_text(json.dumps(out, indent=1))
    runs_first = ", ".join(f"{v:.2f}" for v in first)
    runs_change = ", ".join(f"{v:.2f}" for v in change)
    print(f"{args.shells} shells: first render {out['first_render_median_s']:.2f} s (runs {runs_first}), "
          f"filter change {out['filter_change_median_s']:.2f} s (runs {runs_change}); target 2 s")
    publish("dashboard", f"python -m benchmarks.dashboard --shells {args.shells} --repeat {args.repeat}",
            table(["shells", "first render, median (s)", "runs (s)", "filter change, median (s)", "runs (s)",
                   "target (s)"],
                  [[args.shells, f"{out['first_render_median_s']:.2f}", runs_first,
                    f"{out['filter_change_median_s']:.2f}", runs_change, "2"]]))


if __name__ == "__main__":
    main()
