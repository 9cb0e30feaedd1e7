"""End-to-end throughput: designs per second through the API and worker processes.

    python -m benchmarks.throughput [--n 300] [--workers 1,2,4]
    python -m benchmarks.throughput --contact [--n 40] [--workers 2]

For SQLite (a temporary file) and PostgreSQL (a fresh database on 127.0.0.1:5432) and each worker
count: start the API (uvicorn) and the workers, submit one Sobol sweep of pavilion-sized designs
over HTTP, and time it from the first finished job to the last (steady state; process start-up
and compiled-code loading are reported apart). Writes benchmarks/results/throughput.json and .png.

``--contact`` (performance): the same sweep with and without ``crossing_contact`` in one
run, on SQLite, and the ratio; writes throughput-contact.json and the ``throughput-contact`` section.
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


def run_once(url: str, workers: int, n: int, log: Path, overrides: dict | None = None) -> dict:
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        key = create_key(s, "bench")
        s.commit()
    engine.dispose()
    env = env_for(url, KNITSHELL_CLAIM_BATCH="4", KNITSHELL_POLL_SECONDS="0.05")
    api, base = start_api(env, log)
    # within the preset's valid stretches (core/presets.py): every point is a design to compute
    body = {"preset": "pavilion-2019-linear", "vary": {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]},
            "method": "sobol", "n": n, "seed": 7, **({"overrides": overrides} if overrides else {})}
    t_submit = time.time()
    r = httpx.post(base + "/api/v1/sweeps", json=body, headers={"X-API-Key": key}, timeout=120)
    location = r.headers["Location"]
    t_start = time.time()
    procs = [start(["worker"], env, log) for _ in range(workers)]
    deadline = time.monotonic() + 600
    while True:
        p = httpx.get(base + location, timeout=30).json()
        if p["done"] + p["failed"] >= n:
            break
        if time.monotonic() > deadline:
            raise RuntimeError(f"sweep not finished in 600 s: {p}")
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
            "total_s": times[-1] - t_start, "submit_s": t_start - t_submit, "converged": converged}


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
    args = parser.parse_args()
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
