"""Load, abuse and recovery against the real service: the uvicorn API and worker processes on a
real database, driven by client threads with keep-alive connections. Used by the soak test (short)
and ``python -m benchmarks.soak`` (long)."""

from __future__ import annotations

import random
import statistics
import threading
import time
from pathlib import Path
from typing import Any

import httpx
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from service.store.auth import create_key
from service.store.migrate import upgrade
from service.store.models import Job, JobStatus, Result
from tests.support.processes import env_for, start, start_api, stop

SWEEP = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3], "course_stretch": [1.8, 2.1]},
         "method": "random", "n": 6}


def _client_loop(base: str, key: str, until: float, seed: int, out: dict[str, Any], lock: threading.Lock) -> None:
    rng = random.Random(seed)
    codes: dict[int, int] = {}
    latencies: dict[str, list[float]] = {"read": [], "write": []}
    resets = 0
    sweeps: list[str] = []
    with httpx.Client(base_url=base, timeout=60, headers={"X-API-Key": key}) as c:
        while time.monotonic() < until:
            roll = rng.random()
            kind = "write" if roll < 0.3 else "read"
            t0 = time.perf_counter()
            try:
                if roll < 0.15:
                    r = c.post("/api/v1/jobs", json={"preset": "study-1-10",
                                                     "overrides": {"wale_stretch": round(rng.uniform(1.9, 2.3), 4)}})
                elif roll < 0.3:
                    r = c.post("/api/v1/sweeps", json={**SWEEP, "seed": rng.randrange(10**6)})
                    if r.status_code == 202:
                        sweeps.append(r.headers["Location"])
                elif roll < 0.6:
                    r = c.get("/api/v1/shells", params={"limit": 50, "sort": "apex_height", "order": "desc"})
                elif roll < 0.75:
                    r = c.get("/api/v1/runs")
                elif roll < 0.9 and sweeps:
                    r = c.get(rng.choice(sweeps))
                else:
                    r = c.get("/health")
            except httpx.TransportError:
                resets += 1
                continue
            latencies[kind].append(time.perf_counter() - t0)
            codes[r.status_code] = codes.get(r.status_code, 0) + 1
    with lock:
        for k, v in codes.items():
            out["codes"][k] = out["codes"].get(k, 0) + v
        for k, v in latencies.items():
            out["latency"][k] += v
        out["resets"] += resets
        out["sweeps"] += sweeps


def _percentile(values: list[float], q: float) -> float:
    if not values:
        return 0.0
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _storm(base: str, paths: list[str], key: str | None, ready: Any, go: Any, out: Any) -> None:
    """A crowd in its own process (its client work does not compete with the /health timer):
    one thread and one fresh connection a request, all let go at once."""
    codes: list[int] = []
    lock = threading.Lock()

    clients = [httpx.Client(base_url=base, timeout=120, headers={"X-API-Key": key} if key else {})
               for _ in paths]  # made beforehand: a client's own setup is not the server's load

    def one(client: httpx.Client, path: str) -> None:
        go.wait()
        try:
            code = client.get(path).status_code
        except httpx.HTTPError:
            code = -1
        with lock:
            codes.append(code)

    threads = [threading.Thread(target=one, args=(c, p)) for c, p in zip(clients, paths, strict=True)]
    for t in threads:
        t.start()
    ready.set()
    for t in threads:
        t.join()
    for c in clients:
        c.close()
    out.put(codes)


def _crowd(base: str, paths: list[str], key: str | None, api_pid: int) -> dict[str, Any]:
    """Let ``paths`` loose at once from another process while /health is timed on a kept-alive
    connection every 50 ms; the codes, /health's latencies and the server's resident memory."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    ready, go, out = ctx.Event(), ctx.Event(), ctx.Queue()
    crowd = ctx.Process(target=_storm, args=(base, paths, key, ready, go, out))
    crowd.start()
    health: list[float] = []
    with httpx.Client(base_url=base, timeout=30) as c:
        c.get("/health")
        assert ready.wait(60), "the crowd did not start"
        before = _rss_mb(api_pid)
        peak = before
        go.set()
        while crowd.is_alive() and out.empty() or len(health) < 20:
            t0 = time.perf_counter()
            c.get("/health")
            health.append(time.perf_counter() - t0)
            peak = max(peak, _rss_mb(api_pid))
            time.sleep(0.05)
        codes = out.get(timeout=120)
    crowd.join()
    return {"codes": {c: codes.count(c) for c in sorted(set(codes))}, "health_ms_max": 1e3 * max(health),
            "health_ms_p50": 1e3 * statistics.median(health), "health_samples": len(health),
            "server_rss_growth_mb": peak - before}


def abuse(base: str, key: str, api_pid: int) -> dict[str, Any]:
    """40 concurrent anonymous export requests (bulk downloads and knit exports), then 40 with a
    key for one shell's whole bundle (one queued export: each gets its 202), /health timed
    throughout; then a 200 MB chunked body."""
    # a shell that can be knitted (a knit export of one the catalog knows cannot is a 409 at the door)
    shell = httpx.get(base + "/api/v1/shells", params={"limit": 1, "fabricable": "true"},
                      timeout=30).json()["items"][0]["id"]
    anonymous = ["/api/v1/shells/export.csv", "/api/v1/shells/export.parquet", f"/api/v1/shells/{shell}/export",
                 f"/api/v1/shells/{shell}/export?format=knitout&validate=true"] * 10
    crowd = _crowd(base, anonymous, None, api_pid)
    keyed = _crowd(base, [f"/api/v1/shells/{shell}/export?validate=false"] * 40, key, api_pid)
    sent = 0

    def body():
        nonlocal sent
        for _ in range(200):
            sent += 2**20
            yield b"x" * 2**20

    try:
        code = httpx.post(base + "/api/v1/jobs", content=body(), headers={"X-API-Key": "ks_wrong"},
                          timeout=60).status_code
    except httpx.HTTPError:
        code = -1  # the server closed the connection while the client was still sending
    return {"anonymous_exports": crowd["codes"], "health_ms_max": crowd["health_ms_max"],
            "health_ms_p50": crowd["health_ms_p50"], "anonymous_rss_growth_mb": crowd["server_rss_growth_mb"],
            "keyed_exports": keyed["codes"], "keyed_health_ms_max": keyed["health_ms_max"],
            "keyed_health_ms_p50": keyed["health_ms_p50"], "keyed_rss_growth_mb": keyed["server_rss_growth_mb"],
            "chunked_200mb_status": code, "chunked_bytes_sent_mb": sent / 2**20}


def soak(url: str, seconds: float, clients: int, workers: int, log: Path) -> dict[str, Any]:
    """Clients for ``seconds`` of mixed reads and writes against the API with ``workers`` worker
    processes; then every accepted sweep must complete. Server errors, resets, latencies, counts."""
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        key = create_key(s, "soak")
        s.commit()
    env = env_for(url, KNITSHELL_POLL_SECONDS="0.1")
    api, base = start_api(env, log)
    procs = [start(["worker", "--processes", str(workers)], env, log)]
    out: dict[str, Any] = {"codes": {}, "latency": {"read": [], "write": []}, "resets": 0, "sweeps": []}
    lock = threading.Lock()
    try:
        until = time.monotonic() + seconds
        threads = [threading.Thread(target=_client_loop, args=(base, key, until, k, out, lock))
                   for k in range(clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        deadline = time.monotonic() + 300
        pending = list(out["sweeps"])
        while pending and time.monotonic() < deadline:
            p = httpx.get(base + pending[-1], timeout=30).json()
            if p["expanded"] >= p["n"] and p["done"] + p["failed"] >= p["n"]:
                pending.pop()
            else:
                time.sleep(0.3)
        abused = abuse(base, key, api.pid)
        with Session(engine) as s:
            left = s.scalar(select(func.count()).select_from(Job).where(
                Job.status.in_([JobStatus.QUEUED, JobStatus.RUNNING]))) or 0
            per_design = list(s.scalars(select(func.count()).select_from(Result).group_by(Result.design_id)))
    finally:
        for p in procs:
            stop(p)
        stop(api)
        engine.dispose()
    reads, writes = out["latency"]["read"], out["latency"]["write"]
    return {"seconds": seconds, "clients": clients, "workers": workers,
            "requests": sum(out["codes"].values()), "codes": {str(k): v for k, v in sorted(out["codes"].items())},
            "server_errors": sum(v for k, v in out["codes"].items() if k >= 500), "resets": out["resets"],
            "sweeps_accepted": len(out["sweeps"]), "sweeps_unfinished": len(pending), "jobs_left": int(left),
            "results_duplicated": sum(1 for c in per_design if c > 1),
            "read_p50_ms": 1e3 * _percentile(reads, 0.5), "read_p99_ms": 1e3 * _percentile(reads, 0.99),
            "write_p50_ms": 1e3 * _percentile(writes, 0.5), "write_p99_ms": 1e3 * _percentile(writes, 0.99),
            **abused}


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def export_memory(url: str, rows: int, log: Path) -> dict[str, Any]:
    """A catalog of ``rows`` shells, one CSV export streamed through the real server while its
    resident memory is sampled every 20 ms: the growth, the time, the rows received."""
    from tests.support.seed import seed_catalog

    upgrade(url)
    seed_catalog(url, rows, real=0)
    engine = create_engine(url)
    with Session(engine) as s:
        key = create_key(s, "export")
        s.commit()
    engine.dispose()
    api, base = start_api(env_for(url), log)
    peak = [0.0]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.02):
            peak[0] = max(peak[0], _rss_mb(api.pid))

    try:
        httpx.get(base + "/health", timeout=30)
        before = _rss_mb(api.pid)
        sampler = threading.Thread(target=sample)
        sampler.start()
        t0 = time.perf_counter()
        lines = 0
        with httpx.stream("GET", base + "/api/v1/shells/export.csv", headers={"X-API-Key": key}, timeout=600) as r:
            for chunk in r.iter_text():
                lines += chunk.count("\n")
        seconds = time.perf_counter() - t0
        done.set()
        sampler.join()
    finally:
        done.set()
        stop(api)
    return {"rows": rows, "csv_lines": lines, "seconds": seconds, "rss_before_mb": before, "rss_peak_mb": peak[0],
            "growth_mb": peak[0] - before}
