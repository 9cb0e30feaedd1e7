"""Cold start: the first job of a new worker on a host whose compiled cache is empty.

    python -m benchmarks.coldstart

Each run takes a fresh SQLite catalog with one queued pavilion design (``pavilion-2019-linear``, the
form stage) and starts one ``knitshell worker`` process. Numba's cache is pointed at a directory of
its own (``NUMBA_CACHE_DIR``), empty for a cold start, as on a clean clone or a new host. Three runs:

1. cold cache, the worker warming its kernels before its first claim (the default);
2. cold cache with ``KNITSHELL_WARM_UP=false``: the compile happens inside the claimed job;
3. the cache the first run left, warm.

Reported per run: process start to first claim, and claim to stored result (``jobs.started_at`` to
``jobs.finished_at``). Writes ``benchmarks/results/coldstart.json`` and the ``coldstart`` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import json
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from benchmarks.report import publish, table
from service.store import queue
from service.store.migrate import upgrade
from service.store.models import Job
from service.store.requests import design_from_request
from tests.support.processes import env_for, start, stop

OUT = Path(__file__).resolve().parent / "results"


def _run(cache: Path, warm: bool, work: Path) -> dict[str, Any]:
    url = f"sqlite:///{work / f'catalog-{time.time_ns()}.db'}"
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        params = design_from_request(None, "pavilion-2019-linear", {"check_structure": False}).model_dump(mode="json")
        queue.enqueue(s, params)
        s.commit()
    env = env_for(url, NUMBA_CACHE_DIR=str(cache), KNITSHELL_WARM_UP="true" if warm else "false")
    t0 = time.time()
    proc = start(["worker", "--max-idle", "2"], env, work / "worker.log")
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline:
            with Session(engine) as s:
                job = s.scalars(select(Job)).one()
                if job.status in ("done", "failed"):
                    break
            time.sleep(0.1)
    finally:
        stop(proc)
    engine.dispose()
    assert job.started_at is not None and job.finished_at is not None, job.status
    started, finished = _utc(job.started_at), _utc(job.finished_at)
    return {"warm_up": warm, "status": job.status, "start_to_claim_s": started.timestamp() - t0,
            "claim_to_result_s": (finished - started).total_seconds()}


def _utc(moment: datetime) -> datetime:
    """SQLite hands the stored UTC times back without their zone."""
    return moment if moment.tzinfo is not None else moment.replace(tzinfo=UTC)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        cold = work / "numba-cold"
        rows = [{"cache": "cold", **_run(cold, True, work)},
                {"cache": "cold", **_run(work / "numba-cold-2", False, work)},
                {"cache": "warm", **_run(cold, True, work)}]
    OUT.mkdir(exist_ok=True)
    (OUT / "coldstart.json").write_text(json.dumps(rows, indent=1))
    header = ["compiled cache", "worker warms first", "status", "start to first claim s", "claim to stored result s"]
    body = table(header, [[r["cache"], r["warm_up"], r["status"], f"{r['start_to_claim_s']:.1f}",
                           f"{r['claim_to_result_s']:.2f}"] for r in rows])
    print(body)
    publish("coldstart", "python -m benchmarks.coldstart", body)


if __name__ == "__main__":
    main()
