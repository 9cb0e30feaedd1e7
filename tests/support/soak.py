"""Load, abuse and recovery against the real service: the uvicorn API and worker processes on a
real database, driven by client threads with keep-alive connections. Used by the soak test (short)
and ``python -m benchmarks.soak`` (long)."""

from __future__ import annotations

import os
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
from tests.support.processes import descendants, env_for, start, start_api, stop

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
    one thread and one fresh connection a request, all let go at once (a path ``POST ...`` is posted)."""
    codes: list[int] = []
    lock = threading.Lock()

    clients = [httpx.Client(base_url=base, timeout=120, headers={"X-API-Key": key} if key else {})
               for _ in paths]  # made beforehand: a client's own setup is not the server's load

    def one(client: httpx.Client, path: str) -> None:
        go.wait()
        try:
            if path.startswith("POST "):  # a queued export, its options in the body
                code = client.post(path[5:], json={"validate": "false"}).status_code
            else:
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
    key for one shell's whole bundle (one queued export: each within the key's burst of costly
    requests gets its 202, the rest a 429), /health timed throughout; then a 200 MB chunked body."""
    # a shell that can be knitted (a knit export of one the catalog knows cannot is a 409 at the door)
    shell = httpx.get(base + "/api/v1/shells", params={"limit": 1, "fabricable": "true"},
                      timeout=30).json()["items"][0]["id"]
    anonymous = ["/api/v1/shells/export.csv", "/api/v1/shells/export.parquet", f"/api/v1/shells/{shell}/export",
                 f"/api/v1/shells/{shell}/export?format=knitout&validate=true"] * 10
    crowd = _crowd(base, anonymous, None, api_pid)
    keyed = _crowd(base, [f"POST /api/v1/shells/{shell}/exports"] * 40, key, api_pid)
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


HOSTILE_FORMATS = ["zip", "knitout", "obj", "glb", "3dm", "manifest", "assembly", "stitchmap"]


class _Tally:
    """Answer codes counted across threads (-1: a transport error)."""

    def __init__(self) -> None:
        self.codes: dict[int, int] = {}
        self._lock = threading.Lock()

    def __call__(self, code: int) -> None:
        with self._lock:
            self.codes[code] = self.codes.get(code, 0) + 1


def _before(until: Any) -> bool:
    """Whether the hostile tenant's deadline (a monotonic time, or a shared ``multiprocessing.Value`` of one that
    the soak may move) is still ahead."""
    return time.monotonic() < (until.value if hasattr(until, "value") else until)


def _flood_exports(base: str, key: str, until: Any, count: _Tally) -> None:
    """Knit exports of one shell in every format, the knitout check forced, each one polled so it stays wanted."""
    with httpx.Client(base_url=base, timeout=60, headers={"X-API-Key": key}) as c:
        shell = None
        while shell is None and _before(until):
            items = c.get("/api/v1/shells", params={"limit": 1, "fabricable": "true"}).json()["items"]
            shell = items[0]["id"] if items else None
            time.sleep(0.2)
        polled: set[str] = set()
        k = 0
        while _before(until):
            k += 1
            try:
                r = c.post(f"/api/v1/shells/{shell}/exports",
                           json={"format": HOSTILE_FORMATS[k % len(HOSTILE_FORMATS)], "validate": "true"})
                count(r.status_code)
                if r.status_code in (200, 202):
                    polled.add(r.headers["Location"])
                for location in list(polled):
                    count(c.get(location).status_code)
            except httpx.HTTPError:
                count(-1)
            time.sleep(0.05)


def _slow_download(base: str, key: str, until: Any, count: _Tally) -> None:
    """The catalog's CSV, read 4 KiB a tenth of a second, again and again."""
    with httpx.Client(base_url=base, timeout=120, headers={"X-API-Key": key}) as c:
        while _before(until):
            try:
                with c.stream("GET", "/api/v1/shells/export.csv") as r:
                    count(r.status_code)
                    for _ in r.iter_raw(4 * 2**10):
                        if not _before(until):
                            break
                        time.sleep(0.1)
            except httpx.HTTPError:
                count(-1)
            time.sleep(0.5)


def _flood_work(base: str, key: str, until: Any, count: _Tally) -> None:
    """Sweeps of 5,000 designs and campaigns of 2,000 evaluations at parallelism 64, five a second."""
    with httpx.Client(base_url=base, timeout=60, headers={"X-API-Key": key}) as c:
        k = 0
        while _before(until):
            k += 1
            try:
                if k % 2:
                    r = c.post("/api/v1/sweeps", json={**SWEEP, "n": 5000, "seed": k})
                else:
                    r = c.post("/api/v1/campaigns", json={
                        "preset": "study-1-10", "variables": {"wale_stretch": [1.9, 2.4]},
                        "objective": {"maximize": "apex_height"}, "budget": 2000, "seed": k, "parallelism": 64})
                count(r.status_code)
            except httpx.HTTPError:
                count(-1)
            time.sleep(0.2)


def _hostile(base: str, read_key: str, write_key: str, until: Any, downloads: int, out: dict[str, Any],
             lock: threading.Lock) -> None:
    """A hostile tenant beside the well-behaved clients, until ``until``: a read key flooding knit exports
    (:func:`_flood_exports`) and holding ``downloads`` slow downloads (:func:`_slow_download`); a write key
    flooding sweeps and campaigns past its quota (:func:`_flood_work`). Its codes land in ``out``.
    ``KNITSHELL_SOAK_HOSTILE`` (a comma list of exports, work, downloads) runs only those parts: each
    one's cost, measured alone."""
    count = _Tally()
    parts = os.environ.get("KNITSHELL_SOAK_HOSTILE", "exports,work,downloads").split(",")
    threads = [*([threading.Thread(target=_flood_exports, args=(base, read_key, until, count))]
                 if "exports" in parts else []),
               *([threading.Thread(target=_flood_work, args=(base, write_key, until, count))]
                 if "work" in parts else []),
               *[threading.Thread(target=_slow_download, args=(base, read_key, until, count))
                 for _ in range(downloads if "downloads" in parts else 0)]]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    with lock:
        out["hostile_codes"] = count.codes


def _hostile_main(base: str, read_key: str, write_key: str, until: Any, downloads: int, results: Any) -> None:
    out: dict[str, Any] = {}
    _hostile(base, read_key, write_key, until, downloads, out, threading.Lock())
    results.put(out.get("hostile_codes", {}))


class _HostileProcess:
    """The hostile tenant in a process of its own: its client work (a flood of polls, slow downloads) would
    otherwise hold the load generator's GIL and delay the well-behaved clients' own requests, which the soak
    times (the crowd of :func:`abuse` runs apart for the same reason). ``until`` is on the monotonic clock,
    which every process of the machine shares."""

    def __init__(self, base: str, read_key: str, write_key: str, until: float, downloads: int) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._results = ctx.Queue()
        self._until = ctx.Value("d", until)
        self._proc = ctx.Process(target=_hostile_main, args=(base, read_key, write_key, self._until, downloads,
                                                             self._results))
        self._proc.start()

    def flood_until(self, until: float) -> None:
        """Move the flood's end (monotonic seconds): on, while the soak waits for the well-behaved key's designs,
        or to now."""
        self._until.value = until

    def codes(self) -> dict[int, int]:
        codes: dict[int, int] = self._results.get(timeout=300)
        self._proc.join(60)
        return codes


class _Peak:
    """The largest resident memory of a process, sampled every 0.1 s until stopped."""

    def __init__(self, pid: int) -> None:
        self.pid, self.before = pid, _rss_mb(pid)
        self.peak = self.before
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.1):
            self.peak = max(self.peak, _rss_mb(self.pid))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def _drain(base: str, sweeps: list[str], deadline: float) -> int:
    """Wait for these sweeps to finish; how many did not by ``deadline``."""
    pending = list(sweeps)
    while pending and time.monotonic() < deadline:
        p = httpx.get(base + pending[-1], timeout=30).json()
        if p["expanded"] >= p["n"] and p["done"] + p["failed"] >= p["n"]:
            pending.pop()
        else:
            time.sleep(0.3)
    return len(pending)


def _database_bytes(engine: Any) -> int:
    """The catalog's size on disk: SQLite's file and its write-ahead log, or PostgreSQL's database."""
    if engine.dialect.name == "postgresql":
        with engine.connect() as conn:
            return int(conn.exec_driver_sql("SELECT pg_database_size(current_database())").scalar() or 0)
    path = Path(engine.url.database)
    return sum(p.stat().st_size for p in (path, Path(f"{path}-wal")) if p.exists())


def _cancel_all(engine: Any, key_id: int) -> None:
    """Cancel every sweep and campaign a key queued (as its owner would)."""
    from service.store.campaigns import cancel_campaign
    from service.store.jobs import cancel_sweep
    from service.store.models import Campaign, Sweep

    with Session(engine) as s:
        s.connection(execution_options={"immediate": True})  # SQLite's write lock first (db.py's BEGIN IMMEDIATE)
        for sweep in s.scalars(select(Sweep.id).where(Sweep.key_id == key_id)).all():
            cancel_sweep(s, sweep, key_id, "write")
        for campaign in s.scalars(select(Campaign.id).where(Campaign.key_id == key_id)).all():
            cancel_campaign(s, campaign, key_id, "write")
        s.commit()


FLOOD_CAP = 240.0
"""Seconds the hostile tenant's flood may go on while the soak waits for the well-behaved key's first design."""


def _flood_until_done(engine: Any, key: str, tenant: _HostileProcess, t0: float) -> int:
    """The well-behaved key's designs done once it has one, the hostile flood going on until then (up to
    FLOOD_CAP), then stopped. Not starved is not a rate: on a slow or loaded machine the key's first designs may
    take longer than the clients' window, and a starved key gets none however long the flood goes on."""
    done = _done(engine, _key_id(engine, key))
    tenant.flood_until(t0 + FLOOD_CAP)
    while done == 0 and time.monotonic() < t0 + FLOOD_CAP - 5:
        time.sleep(1.0)
        done = _done(engine, _key_id(engine, key))
    tenant.flood_until(time.monotonic())
    return done


def soak(url: str, seconds: float, clients: int, workers: int, log: Path, *, hostile: bool = False,
         downloads: int = 8) -> dict[str, Any]:
    """Clients for ``seconds`` of mixed reads and writes against the API with ``workers`` worker
    processes (and, with ``hostile``, a hostile tenant beside them: :func:`_hostile`); then every
    accepted sweep of the well-behaved clients must complete. Server errors, resets, latencies,
    counts, the well-behaved clients' designs done per second, the server's memory and the
    database's growth."""
    upgrade(url)
    engine = create_engine(url)
    with Session(engine) as s:
        key, read_key, write_key = (create_key(s, "soak"), create_key(s, "hostile-read", "read"),
                                    create_key(s, "hostile-write", "write"))
        s.commit()
    # an export nobody polls any more stops 10 s after (the hostile tenant's, once it has gone)
    env = env_for(url, KNITSHELL_POLL_SECONDS="0.1", KNITSHELL_MAX_CLAIM_BATCH="100",
                  KNITSHELL_EXPORT_ABANDON_SECONDS="10")
    api, base = start_api(env, log)
    procs = [start(["worker", "--processes", str(workers)], env, log), start(["driver"], env, log)]
    out: dict[str, Any] = {"codes": {}, "latency": {"read": [], "write": []}, "resets": 0, "sweeps": []}
    lock = threading.Lock()
    size_before, memory = _database_bytes(engine), _Peak(api.pid)
    cpu0 = {"api": _cpu_seconds(api.pid), "workers": _cpu_seconds(procs[0].pid),
            "driver": _cpu_seconds(procs[1].pid)}
    try:
        t0 = time.monotonic()
        until = t0 + seconds
        threads = [threading.Thread(target=_client_loop, args=(base, key, until, k, out, lock))
                   for k in range(clients)]
        tenant = _HostileProcess(base, read_key, write_key, until, downloads) if hostile else None
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        done_in_window = _done(engine, _key_id(engine, key))
        if tenant is not None:
            done_in_window = _flood_until_done(engine, key, tenant, t0)
            out["hostile_codes"] = tenant.codes()
        window = time.monotonic() - t0
        hostile_done = _done(engine, _key_id(engine, write_key))
        cpu = {"api": _cpu_seconds(api.pid), "workers": _cpu_seconds(procs[0].pid),
               "driver": _cpu_seconds(procs[1].pid)}
        cpu = {k: round((v - cpu0[k]) / window, 2) for k, v in cpu.items()}
        _cancel_all(engine, _key_id(engine, write_key))
        deadline = time.monotonic() + 300
        unfinished = _drain(base, out["sweeps"], deadline)
        drained = time.monotonic() - t0
        while time.monotonic() < deadline and _active(engine):
            time.sleep(0.3)  # the hostile key's running jobs and exports end
        abused = abuse(base, key, api.pid)
        with Session(engine) as s:
            left = s.scalar(select(func.count()).select_from(Job).where(
                Job.status.in_([JobStatus.QUEUED, JobStatus.RUNNING]))) or 0
            per_design = list(s.scalars(select(func.count()).select_from(Result).group_by(Result.design_id)))
        size_after = _database_bytes(engine)
    finally:
        memory.stop()
        for p in procs:
            stop(p)
        stop(api)
        engine.dispose()
    reads, writes = out["latency"]["read"], out["latency"]["write"]
    hostile_codes = out.get("hostile_codes", {})
    return {"seconds": seconds, "clients": clients, "workers": workers, "hostile": hostile,
            "hostile_codes": {str(k): v for k, v in sorted(hostile_codes.items())},
            "hostile_server_errors": sum(v for k, v in hostile_codes.items() if k >= 500 and k != 503 or k < 0),
            "designs_per_s": done_in_window / window, "hostile_designs_per_s": hostile_done / window,
            "sweeps_drained_s": drained, "cpu_cores": cpu,
            "server_rss_before_mb": memory.before, "server_rss_peak_mb": memory.peak,
            "database_growth_mb": (size_after - size_before) / 2**20,
            "requests": sum(out["codes"].values()), "codes": {str(k): v for k, v in sorted(out["codes"].items())},
            "server_errors": sum(v for k, v in out["codes"].items() if k >= 500), "resets": out["resets"],
            "sweeps_accepted": len(out["sweeps"]), "sweeps_unfinished": unfinished, "jobs_left": int(left),
            "results_duplicated": sum(1 for c in per_design if c > 1),
            "read_p50_ms": 1e3 * _percentile(reads, 0.5), "read_p99_ms": 1e3 * _percentile(reads, 0.99),
            "write_p50_ms": 1e3 * _percentile(writes, 0.5), "write_p99_ms": 1e3 * _percentile(writes, 0.99),
            **abused}


def _key_id(engine: Any, token: str) -> int:
    from service.store.auth import key_info

    with Session(engine) as s:
        info = key_info(s, token)
    assert info is not None
    return info[0]


def _done(engine: Any, key_id: int) -> int:
    """The well-behaved key's designs computed (jobs done) so far."""
    with Session(engine) as s:
        return int(s.scalar(select(func.count()).select_from(Job).where(
            Job.key_id == key_id, Job.status == JobStatus.DONE, Job.started_at.is_not(None))) or 0)


def _active(engine: Any) -> bool:
    """Any job running, or any export queued or running."""
    from service.store.models import Export

    with Session(engine) as s:
        return bool(s.scalar(select(func.count()).select_from(Job).where(Job.status == JobStatus.RUNNING))
                    or s.scalar(select(func.count()).select_from(Export).where(
                        Export.status.in_(["queued", "running"]))))


def _cpu_seconds(pid: int) -> float:
    """CPU time of a process and its children that ended, plus its live descendants' (from /proc), s."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for p in {pid, *descendants(pid)}:
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += sum(int(f) for f in fields[11:15]) / tick  # utime, stime, cutime, cstime
    return total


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


def download_memory(url: str, size_mb: int, clients: int, log: Path) -> dict[str, Any]:
    """One export of ``size_mb`` MB in the catalog, ``clients`` slow downloads of it at once through the real
    server (64 KiB read every 20 ms, each on its own connection, four a key: the server's cap is what is
    met, not a key's): the codes, the bytes each download got, and the server's resident memory before,
    at peak and after."""
    from service.store import exports
    from service.store.models import Design, Export, ExportStatus

    upgrade(url)
    engine = create_engine(url)
    blob = bytes(range(256)) * (size_mb * 2**20 // 256)
    with Session(engine) as s:
        keys = [create_key(s, f"download-{k}") for k in range((clients + 3) // 4)]
        design = Design(hash="d" * 64, params={})
        s.add(design)
        s.flush()
        shell = Result(design_id=design.id, solver_version="x", status="converged", metrics={})
        s.add(shell)
        s.flush()
        row = Export(cache_key="k" * 64, shell_id=shell.id, solver_version="x", options={}, status=ExportStatus.DONE,
                     progress=1.0, attempts=1, wanted_at=time.time(), filename="big.zip",
                     media_type="application/zip", content=blob, size=len(blob), check="not run")
        s.add(row)
        s.commit()
        ident = row.id
    engine.dispose()
    del blob
    api, base = start_api(env_for(url), log)
    got: list[tuple[int, int]] = []
    lock = threading.Lock()

    def slow(key: str) -> None:
        try:
            with httpx.stream("GET", f"{base}/api/v1/exports/{ident}/download", headers={"X-API-Key": key},
                              timeout=300) as r:
                n = 0
                for piece in r.iter_raw(64 * 2**10):
                    n += len(piece)
                    time.sleep(0.02)
                code = r.status_code
        except httpx.HTTPError:
            code, n = -1, 0
        with lock:
            got.append((code, n))

    try:
        httpx.get(base + "/health", timeout=30)
        memory = _Peak(api.pid)
        threads = [threading.Thread(target=slow, args=(keys[k % len(keys)],)) for k in range(clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        time.sleep(1.0)
        after = _rss_mb(api.pid)
        memory.stop()
    finally:
        stop(api)
    codes = [c for c, _ in got]
    return {"size_mb": size_mb, "clients": clients, "codes": {c: codes.count(c) for c in sorted(set(codes))},
            "complete": sum(1 for c, n in got if c == 200 and n == size_mb * 2**20),
            "rss_before_mb": memory.before, "rss_peak_mb": memory.peak, "rss_after_mb": after,
            "chunk_bytes": exports.CHUNK_BYTES}
