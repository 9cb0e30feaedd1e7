"""Catalog cost as it grows: query latency and queue cost per job at 10^3, 10^4, 10^5 shells.

    python -m benchmarks.catalog [--sizes 1000,10000,100000]

Fills a fresh SQLite file and a fresh PostgreSQL database with synthetic results (random metric
values, real schema via the migrations), then times, at each size: the catalog query the
dashboards make (feasible, two range filters, sorted by a metric, 50 rows), its next page, a
Pareto query, and one job's queue round trip (enqueue, claim, complete). Writes
benchmarks/results/catalog.json.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
from sqlalchemy import insert
from sqlalchemy.orm import Session

from benchmarks.report import publish, table
from core.versions import SOLVER_VERSION
from service import store
from service.store import queue
from service.store.db import make_engine
from service.store.migrate import upgrade
from service.store.models import Design, Result
from tests.support.pg import backend_database

OUT = Path(__file__).resolve().parent / "results"


def fill(engine, n: int, rng: np.random.Generator) -> None:
    with Session(engine) as s:
        ids = list(s.scalars(insert(Design).returning(Design.id),
                             [{"hash": uuid.uuid4().hex + uuid.uuid4().hex, "params": {"wale_stretch": float(w)}}
                              for w in rng.uniform(1.6, 2.4, n)]))
        apex = rng.uniform(0.5, 4.0, n)
        rows = [{"design_id": i, "solver_version": SOLVER_VERSION, "status": "converged", "metrics": {},
                 "apex_height": float(a), "min_opening_height": float(a * 0.8), "petal_width": float(w),
                 "feasible": bool(f)}
                for i, a, w, f in zip(ids, apex, rng.uniform(1.0, 1.4, n), rng.random(n) < 0.6, strict=True)]
        s.execute(insert(Result), rows)
        s.commit()


def timed(fn, repeats: int = 7) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out) * 1e3


def measure(engine) -> dict:
    filters = {"feasible": "true", "min_apex_height": "2.5", "max_petal_width": "1.25"}
    with Session(engine) as s:
        first = store.list_shells(s, filters=filters, sort="apex_height", order="desc", limit=50, cursor=None,
                                    fields=None)
        cursor = first["next_cursor"]
        q1 = timed(lambda: store.list_shells(s, filters=filters, sort="apex_height", order="desc", limit=50,
                                               cursor=None, fields=None))
        q2 = timed(lambda: store.list_shells(s, filters=filters, sort="apex_height", order="desc", limit=50,
                                               cursor=cursor, fields=None))
        par = timed(lambda: store.pareto(s, "apex_height:max,petal_width:min", {"feasible": "true"}), repeats=3)

    def job() -> None:
        with Session(engine) as s:
            enqueue_job = queue.enqueue(s, {"bench": uuid.uuid4().hex})
            s.commit()
            design_id = enqueue_job.design_id
        claimed = queue.claim(engine, "bench", 1, 60.0)
        row = {"solver_version": SOLVER_VERSION, "status": "converged", "metrics": {}, "form": None}
        queue.complete(engine, "bench", claimed[0][0], design_id, row)

    return {"query_ms": q1, "next_page_ms": q2, "pareto_ms": par, "job_roundtrip_ms": timed(job, repeats=15)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="1000,10000,100000")
    args = parser.parse_args()
    sizes = [int(x) for x in args.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for backend in ("sqlite", "postgresql"):
            with backend_database(backend, tmp, "catalog") as url:
                upgrade(url)
                engine = make_engine(url)
                rng = np.random.default_rng(1)
                have = 0
                for size in sizes:
                    fill(engine, size - have, rng)
                    have = size
                    row = {"backend": backend, "shells": size, **measure(engine)}
                    rows.append(row)
                    print(f"{backend:10s} {size:7d} shells: query {row['query_ms']:6.1f} ms, next page "
                          f"{row['next_page_ms']:6.1f} ms, pareto {row['pareto_ms']:7.1f} ms, job round trip "
                          f"{row['job_roundtrip_ms']:5.1f} ms", flush=True)
                engine.dispose()
    OUT.mkdir(exist_ok=True)
    (OUT / "catalog.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {OUT / 'catalog.json'}")
    publish("catalog", f"python -m benchmarks.catalog --sizes {args.sizes}",
            table(["database", "shells", "dashboard query (ms)", "next page (ms)", "Pareto (ms)",
                   "job round trip (ms)"],
                  [[r["backend"], r["shells"], f"{r['query_ms']:.1f}", f"{r['next_page_ms']:.1f}",
                    f"{r['pareto_ms']:.1f}", f"{r['job_roundtrip_ms']:.1f}"] for r in rows]))


if __name__ == "__main__":
    main()
