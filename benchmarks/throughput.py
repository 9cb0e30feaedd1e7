"""End-to-end throughput: designs per second through the API and worker processes.

    python -m benchmarks.throughput [--n 300] [--workers 1,2,4]
    python -m benchmarks.throughput --contact [--n 40] [--workers 2]
    python -m benchmarks.throughput --physical [--n 4] [--workers 2]

For SQLite (a temporary file) and PostgreSQL (a fresh database on 127.0.0.1:5432) and each worker
count: start the API (uvicorn) and the workers, submit one Sobol sweep of pavilion-sized designs
over HTTP, and time it from the first finished job to the last (steady state; process start-up
and compiled-code loading are reported apart). Writes benchmarks/results/throughput.json and .png.

``--contact`` (performance): the same sweep with and without ``crossing_contact`` in one
run, on SQLite, and the ratio; writes throughput-contact.json and the ``throughput-contact`` section.

``--physical``: a catalog sweep of the physical pavilion (``pavilion-2019``: the knit as knitted, sockets,
self-weight, the gravity path and every load case) beside the same sweep of the sketch model
(``pavilion-2019-linear``, 25 x as many designs) in one run, on SQLite; designs per second per core against
the target of 1 (issue 32), and each verdict's count. Writes throughput-physical.json and its section.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import httpx
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from benchmarks.report import PAGE, publish, table
from service.store.auth import create_key
from service.store.migrate import upgrade
from service.store.models import Job, Result
from tests.support.pg import backend_database
from tests.support.processes import env_for, start, start_api, stop

OUT = Path(__file__).resolve().parent / "results"


def _finish_times(url: str) -> list[float]:
    engine = create_engine(url)
    with Session(engine) as s:
        times = [t.timestamp() for t in s.scalars(select(Job.finished_at).where(Job.finished_at.is_not(None)))]
        assert s.scalar(select(func.count()).select_from(Job).where(Job.status != "done")) == 0
    engine.dispose()
    return sorted(times)


def run_once(url: str, workers: int, n: int, log: Path, overrides: dict | None = None,
             preset: str = "pavilion-2019-linear", deadline_s: float = 600.0, **env: str) -> dict:
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        key = create_key(s, "bench")
        s.commit()
    engine.dispose()
    env = env_for(url, **{"KNITSHELL_CLAIM_BATCH": "4", "KNITSHELL_POLL_SECONDS": "0.05", **env})
    api, base = start_api(env, log)
    # within the preset's valid stretches (core/presets.py): every point is a design to compute
    body = {"preset": preset, "vary": {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]},
            "method": "sobol", "n": n, "seed": 7, **({"overrides": overrides} if overrides else {})}
    t_submit = time.time()
    r = httpx.post(base + "/api/v1/sweeps", json=body, headers={"X-API-Key": key}, timeout=120)
    location = r.headers["Location"]
    t_start = time.time()
    procs = [start(["worker"], env, log) for _ in range(workers)]
    deadline = time.monotonic() + deadline_s
    while True:
        progress = httpx.get(base + location, timeout=30).json()
        if progress["done"] + progress["failed"] >= n:
            break
        if time.monotonic() > deadline:
            raise RuntimeError(f"sweep not finished in {deadline_s:.0f} s: {progress}")
        time.sleep(0.2)
    for p in procs:
        stop(p)
    stop(api)
    times = _finish_times(url)
    engine = create_engine(url)
    with Session(engine) as s:
        converged = s.scalar(select(func.count()).select_from(Result).where(Result.converged.is_(True))) or 0
    engine.dispose()
    steady = (n - 1) / max(times[-1] - times[0], 1e-9)
    return {"workers": workers, "n": n, "designs_per_s": steady, "first_result_s": times[0] - t_start,
            "total_s": times[-1] - t_start, "submit_s": t_start - t_submit, "converged": converged,
            "overall_designs_per_s": n / max(times[-1] - t_start, 1e-9),
            "verdicts": {k: progress.get(k, 0) for k in ("feasible", "form_only", "infeasible", "failed")}}


def physical(n: int, workers: int) -> None:
    """A catalog sweep of the physical pavilion beside the sketch model's, in one run (SQLite)."""
    import os

    cores = min(workers, os.cpu_count() or 1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bench.log"
        for model, preset, count in (("sketch (linear)", "pavilion-2019-linear", 25 * n),
                                     ("physical", "pavilion-2019", n)):
            with backend_database("sqlite", tmp, preset) as url:
                row = {"model": model, "preset": preset,
                       **run_once(url, workers, count, log, preset=preset, deadline_s=3600.0 * max(1, n // 2),
                                  # a physical design is minutes: one a claim (each worker its own), no time limit
                                  **({"KNITSHELL_CLAIM_BATCH": "1", "KNITSHELL_JOB_TIMEOUT_SECONDS": "7200"}
                                     if preset == "pavilion-2019" else {}))}
            row["designs_per_s_per_core"] = row["overall_designs_per_s"] / cores
            rows.append(row)
            print(f"{model}: {row['n']} designs in {row['total_s']:.1f} s with {workers} workers: "
                  f"{row['designs_per_s_per_core']:.4g} designs/s per core; verdicts {row['verdicts']}")
    OUT.mkdir(exist_ok=True)
    (OUT / "throughput-physical.json").write_text(json.dumps(rows, indent=1))
    sketch, phys = rows
    body = table(["model", "preset", "workers", "designs", "total (s)", "designs/s per core", "s per design per core",
                  "feasible", "form only", "infeasible", "failed"],
                 [[r["model"], r["preset"], r["workers"], r["n"], f"{r['total_s']:.1f}",
                   f"{r['designs_per_s_per_core']:.4g}", f"{1 / r['designs_per_s_per_core']:.3g}",
                   *[r["verdicts"][k] for k in ("feasible", "form_only", "infeasible", "failed")]] for r in rows])
    body += (f"\n\nThe physical pavilion (the whole evaluation: the gravity path through its limit points and every "
             f"load case) costs {sketch['designs_per_s_per_core'] / phys['designs_per_s_per_core']:.0f} x the sketch "
             f"model a design; the target is 1 physical design per second per core, "
             f"{1 / phys['designs_per_s_per_core']:.0f} x away. Wall clock from the workers' start to the last "
             "result (start-up and compilation included: a physical design's solve dwarfs them).")
    print(body)
    publish("throughput-physical", f"python -m benchmarks.throughput --physical --n {n} --workers {workers}", body)


def contact(n: int, workers: int) -> None:
    """The sweep with crossing contact off and on, in one run (SQLite)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bench.log"
        for on in (False, True):
            with backend_database("sqlite", tmp, f"contact{int(on)}") as url:
                rows.append({"crossing_contact": on,
                             **run_once(url, workers, n, log, {"crossing_contact": True} if on else None)})
            r = rows[-1]
            print(f"crossing_contact={on}: {r['designs_per_s']:.2f} designs/s steady, {r['n']} in {r['total_s']:.1f} s")
    OUT.mkdir(exist_ok=True)
    (OUT / "throughput-contact.json").write_text(json.dumps(rows, indent=1))
    ratio = rows[1]["designs_per_s"] / rows[0]["designs_per_s"]
    body = table(["crossing_contact", "workers", "designs/s (steady)", "designs", "converged", "total (s)"],
                 [[r["crossing_contact"], r["workers"], f"{r['designs_per_s']:.2f}", r["n"], r["converged"],
                   f"{r['total_s']:.1f}"] for r in rows])
    body += (f"\n\nWith contact the catalog computes {ratio:.3f} times as many designs a second "
             f"({100 * (1 - ratio):.0f} % fewer). `crossing_contact` is off by default: a sweep that needs "
             "only shapes leaves it out.")
    print(body)
    publish("throughput-contact", f"python -m benchmarks.throughput --contact --n {n} --workers {workers}", body)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--n", type=int, default=None)
    parser.add_argument("--workers", default=None)
    parser.add_argument("--contact", action="store_true", help="with and without crossing contact, one run")
    parser.add_argument("--physical", action="store_true", help="the physical pavilion beside the sketch model")
    args = parser.parse_args()
    if args.physical:
        physical(args.n or 4, int(args.workers or 2))
        return
    if args.contact:
        contact(args.n or 40, int(args.workers or 2))
        return
    args.n = args.n or 300
    args.workers = args.workers or "1,2,4"
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "bench.log"
        for backend in ("sqlite", "postgresql"):
            for w in [int(x) for x in args.workers.split(",")]:
                with backend_database(backend, tmp, f"bench{w}") as url:
                    row = {"backend": backend, **run_once(url, w, args.n, log)}
                rows.append(row)
                print(f"{backend:10s} {w} workers: {row['designs_per_s']:7.1f} designs/s steady, first result after "
                      f"{row['first_result_s']:.1f} s, {row['n']} designs in {row['total_s']:.1f} s "
                      f"(submit {row['submit_s']:.2f} s)")
    OUT.mkdir(exist_ok=True)
    (OUT / "throughput.json").write_text(json.dumps(rows, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for backend in ("sqlite", "postgresql"):
        pts = [r for r in rows if r["backend"] == backend]
        ax.plot([r["workers"] for r in pts], [r["designs_per_s"] for r in pts], "o-", label=backend)
    ax.set_xlabel("worker processes (2 cores)")
    ax.set_ylabel("designs per second (steady)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(PAGE.parent / "throughput.png", dpi=110)
    print(f"wrote {OUT / 'throughput.json'} and {PAGE.parent / 'throughput.png'}")
    publish("throughput", f"python -m benchmarks.throughput --n {args.n} --workers {args.workers}",
            table(["database", "workers", "designs/s (steady)", "first result (s)", "designs", "total (s)",
                   "submit (s)"],
                  [[r["backend"], r["workers"], f"{r['designs_per_s']:.1f}", f"{r['first_result_s']:.1f}", r["n"],
                    f"{r['total_s']:.1f}", f"{r['submit_s']:.2f}"] for r in rows]))


if __name__ == "__main__":
    main()
