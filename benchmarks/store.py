"""The store's ceiling: results stored per second against worker processes.

    python -m benchmarks.store [--workers 1,2,4,8,16] [--costs 0,1,10] [--jobs 6000] [--batch 4,50]

The real store, worker loop and queue; only the evaluation is replaced, by :func:`standin`: it
waits a fixed cost and returns a realistic results row (the metrics and packed form of
``pavilion-2019-linear``, computed once beforehand). A sweep is queued and expanded before the
workers start; the rate is measured from the first stored result to the last. Meanwhile this
process runs the dashboard's catalog query (the 50 tallest shells, ``list_shells``) every 0.2 s,
and the table reports its median and largest latency.

SQLite (a temporary file) and PostgreSQL (a fresh database on 127.0.0.1:5432). Writes
``benchmarks/results/store.json`` and ``.png`` and the ``store`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from benchmarks.report import publish, table
from service.store.jobs import expand_sweeps, submit_sweep
from service.store.migrate import upgrade
from service.store.models import Job
from service.store.requests import design_from_request
from service.store.shells import list_shells
from tests.support.pg import backend_database
from tests.support.processes import env_for, start, stop

OUT = Path(__file__).resolve().parent / "results"
_ROW: dict[str, Any] | None = None


def standin(params: dict[str, Any]) -> dict[str, Any]:
    """The stand-in evaluation: ``KNITSHELL_STANDIN_MS`` of waiting, then the stored row of
    ``KNITSHELL_STANDIN_ROW`` (a real pavilion result)."""
    global _ROW
    if _ROW is None:
        raw = json.loads(Path(os.environ["KNITSHELL_STANDIN_ROW"]).read_text())
        raw["form"] = base64.b64decode(raw["form"]) if raw.get("form") else None
        _ROW = raw
    cost = float(os.environ.get("KNITSHELL_STANDIN_MS", "0")) / 1e3
    if cost > 0:
        time.sleep(cost)
    return dict(_ROW)


def _row_file(work: Path) -> Path:
    from workers.task import run_design

    params = design_from_request(None, "pavilion-2019-linear", {"check_structure": False}).model_dump(mode="json")
    row = run_design(params)
    row["form"] = base64.b64encode(row["form"]).decode() if row.get("form") else None
    path = work / "row.json"
    path.write_text(json.dumps(row, default=str))
    return path


def _catalog_latency(url: str, stop_event: threading.Event, out: list[float]) -> None:
    engine = create_engine(url)
    while not stop_event.wait(0.2):
        t0 = time.perf_counter()
        with Session(engine) as s:
            list_shells(s, filters={}, sort="apex_height", order="desc", limit=50, cursor=None, fields=None)
        out.append((time.perf_counter() - t0) * 1e3)
    engine.dispose()


def run_once(url: str, workers: int, cost_ms: float, jobs: int, batch: str, row: Path, log: Path) -> dict[str, Any]:
    """One sweep of ``jobs`` stand-in jobs through ``workers`` processes; ``batch`` a fixed claim size
    or ``auto`` (the defaults: claims sized to about a second of work, up to 100)."""
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        base = design_from_request(None, "pavilion-2019-linear", None)
        submit_sweep(s, base, {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]}, "sobol", jobs, 7,
                     max(jobs, 10_000))
        s.commit()
    expand_sweeps(engine)
    env = env_for(url, KNITSHELL_EVALUATOR="benchmarks.store:standin", KNITSHELL_STANDIN_MS=str(cost_ms),
                  KNITSHELL_STANDIN_ROW=str(row), KNITSHELL_CLAIM_BATCH="4" if batch == "auto" else batch,
                  KNITSHELL_MAX_CLAIM_BATCH="100" if batch == "auto" else batch, KNITSHELL_POLL_SECONDS="0.05",
                  KNITSHELL_LEASE_SECONDS="30", KNITSHELL_HEARTBEAT_SECONDS="2", KNITSHELL_WARM_UP="false")
    latencies: list[float] = []
    stop_event = threading.Event()
    watcher = threading.Thread(target=_catalog_latency, args=(url, stop_event, latencies), daemon=True)
    procs = [start(["worker", "--max-idle", "1"], env, log) for _ in range(workers)]
    watcher.start()
    deadline = time.monotonic() + 900
    try:
        while time.monotonic() < deadline:
            with Session(engine) as s:
                left = s.scalar(select(func.count()).select_from(Job).where(Job.status.in_(("queued", "running"))))
            if not left:
                break
            time.sleep(0.25)
    finally:
        stop_event.set()
        for p in procs:
            stop(p)
        watcher.join(timeout=10)
    with Session(engine) as s:
        times = sorted(t.timestamp() for t in s.scalars(select(Job.finished_at).where(Job.status == "done")))
        failed = s.scalar(select(func.count()).select_from(Job).where(Job.status != "done"))
    engine.dispose()
    span = times[-1] - times[0] if len(times) > 1 else float("nan")
    lat = sorted(latencies) or [float("nan")]
    return {"workers": workers, "cost_ms": cost_ms, "batch": batch, "jobs": len(times), "not_done": int(failed or 0),
            "per_second": (len(times) - 1) / span if span > 0 else float("nan"),
            "catalog_p50_ms": lat[len(lat) // 2], "catalog_max_ms": lat[-1]}


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for key in sorted({(r["backend"], r["cost_ms"], r["batch"]) for r in rows}):
        pts = sorted((r["workers"], r["per_second"]) for r in rows if (r["backend"], r["cost_ms"], r["batch"]) == key)
        ax.plot(*zip(*pts, strict=True), marker="o", label=f"{key[0]}, {key[1]:g} ms jobs, batch {key[2]}")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("worker processes (2 cores)")
    ax.set_ylabel("results stored per second")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", default="1,2,4,8,16")
    ap.add_argument("--costs", default="0,1,10")
    ap.add_argument("--batch", default="4,auto", help="claim sizes: numbers (fixed) or auto (the default sizing)")
    ap.add_argument("--jobs", type=int, default=6000)
    ap.add_argument("--backends", default="postgresql,sqlite")
    args = ap.parse_args()
    workers = [int(w) for w in args.workers.split(",")]
    costs = [float(c) for c in args.costs.split(",")]
    batches = args.batch.split(",")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        row = _row_file(work)
        for backend in args.backends.split(","):
            for cost in costs:
                for batch in batches:
                    for w in workers:
                        n = args.jobs if cost == 0 else min(args.jobs, int(20 * w * 1000 / max(cost, 1.0)))
                        with backend_database(backend, tmp, f"store{len(rows)}") as url:
                            r = run_once(url, w, cost, n, batch, row, work / "workers.log")
                        r["backend"] = backend
                        rows.append(r)
                        print(json.dumps(r), flush=True)
    OUT.mkdir(exist_ok=True)
    (OUT / "store.json").write_text(json.dumps(rows, indent=1))
    _plot(rows, OUT / "store.png")
    body = table(["database", "job cost ms", "claim batch", "workers", "results / s", "catalog p50 ms",
                  "catalog max ms", "jobs"],
                 [[r["backend"], f"{r['cost_ms']:g}", r["batch"], r["workers"], f"{r['per_second']:.0f}",
                   f"{r['catalog_p50_ms']:.1f}", f"{r['catalog_max_ms']:.1f}", r["jobs"]] for r in rows])
    print(body)
    publish("store", "python -m benchmarks.store " + " ".join(f"--{k} {v}" for k, v in vars(args).items()), body)


if __name__ == "__main__":
    main()
