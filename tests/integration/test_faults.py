"""Faults the workers must survive by themselves: the database going away under them,
a worker killed with jobs in hand. Real processes, real databases; nothing lost or done twice."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from core.shell.presets import preset
from service.store.jobs import submit_sweep
from service.store.migrate import upgrade
from service.store.models import Job, JobStatus, Result, Worker
from tests.support.processes import env_for, start, stop

pytestmark = pytest.mark.serial  # timing bounds or a CPU hog: run alone, after the parallel part (Makefile)

VARY = {"wale_stretch": [1.9, 2.3], "course_stretch": [1.8, 2.1]}


def _sweep(url: str, name: str, n: int, **overrides: object) -> None:
    engine = create_engine(url)
    with Session(engine) as s:
        base = preset(name).model_copy(update=overrides)
        submit_sweep(s, base, VARY, "sobol", n, 1, 100_000)
        s.commit()
    engine.dispose()


def _status(url: str) -> tuple[dict[str, int], list[int]]:
    engine = create_engine(url)
    with Session(engine) as s:
        status = dict(s.execute(select(Job.status, func.count()).group_by(Job.status)).all())
        per_design = list(s.scalars(select(func.count()).select_from(Result).group_by(Result.design_id)).all())
    engine.dispose()
    return {str(k): int(v) for k, v in status.items()}, per_design


def _wait(url: str, n: int, timeout: float) -> dict[str, int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            status, _ = _status(url)
        except Exception:  # noqa: BLE001 - the database is being restarted
            status = {}
        if status.get("done", 0) + status.get("failed", 0) >= n:
            return status
        time.sleep(0.3)
    raise AssertionError(f"not finished in {timeout} s: {status}")


def _live(url: str, within: float) -> set[str]:
    engine = create_engine(url)
    with Session(engine) as s:
        owners = set(s.scalars(select(Worker.owner).where(Worker.last_seen > time.time() - within)).all())
    engine.dispose()
    return owners


def _restart_postgres() -> None:
    version = sorted(os.listdir("/etc/postgresql"))[-1]
    subprocess.run(["pg_ctlcluster", "--skip-systemctl-redirect", version, "main", "restart"], check=True,
                   capture_output=True, timeout=120)


def test_workers_survive_a_postgresql_restart_mid_sweep(postgres_url: str, tmp_path: Path) -> None:
    """The server restarts while two worker processes work a sweep: both keep going (no exit, no
    respawn needed), the sweep completes, every design has exactly one result."""
    upgrade(postgres_url)
    n = 256
    env = env_for(postgres_url)
    log = tmp_path / "workers.log"
    workers = start(["worker", "--processes", "2"], env, log)
    try:
        _sweep(postgres_url, "study-1-10", n)
        deadline = time.monotonic() + 120
        while _status(postgres_url)[0].get("done", 0) < 5:
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
        _restart_postgres()
        left = n - _status(postgres_url)[0].get("done", 0)
        status = _wait(postgres_url, n, 240)
        assert status == {"done": n}, status
        _, per_design = _status(postgres_url)
        assert len(per_design) == n and set(per_design) == {1}
        assert workers.poll() is None, log.read_text()[-3000:]
        assert "database unavailable" in log.read_text()  # it did go away under them
        assert left > 0  # and the restart came mid-sweep
    finally:
        stop(workers)
        if subprocess.run(["pg_isready", "-h", "127.0.0.1"], capture_output=True).returncode != 0:
            _restart_postgres()


def test_workers_survive_a_sqlite_write_lock_past_their_busy_timeout(sqlite_url: str, tmp_path: Path) -> None:
    """Another process holds SQLite's write lock for 4 s, four times the workers' busy timeout: they
    back off and go on, and the sweep completes with nothing lost or duplicated."""
    upgrade(sqlite_url)
    n = 256
    env = env_for(sqlite_url, KNITSHELL_SQLITE_BUSY_MS="1000")
    log = tmp_path / "workers.log"
    workers = start(["worker", "--processes", "2"], env, log)
    try:
        _sweep(sqlite_url, "study-1-10", n)
        deadline = time.monotonic() + 120
        while _status(sqlite_url)[0].get("done", 0) < 5:
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
        conn = sqlite3.connect(sqlite_url.removeprefix("sqlite:///"), isolation_level=None)
        conn.execute("BEGIN IMMEDIATE")
        time.sleep(4.0)
        left = n - int(conn.execute("SELECT count(*) FROM jobs WHERE status = 'done'").fetchone()[0])
        conn.execute("ROLLBACK")
        conn.close()
        status = _wait(sqlite_url, n, 240)
        assert status == {"done": n}, status
        _, per_design = _status(sqlite_url)
        assert len(per_design) == n and set(per_design) == {1}
        assert workers.poll() is None, log.read_text()[-3000:]
        assert "database unavailable" in log.read_text()
        assert left > 0
    finally:
        stop(workers)


def test_a_killed_worker_is_respawned_and_its_jobs_redone_within_seconds(database_url: str, tmp_path: Path) -> None:
    """SIGKILL one of two worker processes while it holds a job, under a 120 s lease: the parent
    starts a new one, and the job is claimed again once its worker is seen dead (3 s here), not
    when the lease ends, and done again within 15 s of the kill; the sweep completes with one
    result per design. One job a claim: the time measured is the reclaim's and that job's own
    (about 1.7 s), not the rest of the sweep's (with three a claim, the survivor's own batch came
    first and the figure was 10-17 s on a loaded machine)."""
    upgrade(database_url)
    n = 6
    env = env_for(database_url, KNITSHELL_LEASE_SECONDS="120", KNITSHELL_DEAD_AFTER_SECONDS="3",
                  KNITSHELL_CLAIM_BATCH="1")
    log = tmp_path / "workers.log"
    workers = start(["worker", "--processes", "2"], env, log)
    try:
        deadline = time.monotonic() + 120
        while len(_live(database_url, 2.0)) < 2:
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            time.sleep(0.2)
        # about a second a design: the physical bar net's weightless form (the triangles' gravity path takes
        # some 20 s, longer than the 15 s this measures)
        _sweep(database_url, "pavilion-2019", n, check_structure=False, membrane_element="bars", self_weight=False)
        engine = create_engine(database_url)
        victim = None
        while victim is None:
            assert time.monotonic() < deadline, log.read_text()[-3000:]
            with Session(engine) as s:
                victim = s.scalar(select(Job.lease_owner).where(Job.status == JobStatus.RUNNING).limit(1))
            time.sleep(0.05)
        os.kill(int(victim.split(":")[1]), signal.SIGKILL)
        killed_at = time.monotonic()
        with Session(engine) as s:
            held = set(s.scalars(select(Job.id).where(Job.lease_owner == victim)).all())
        took = None
        while took is None and time.monotonic() < deadline:
            with Session(engine) as s:
                redone = s.scalar(select(func.count()).select_from(Job).where(
                    Job.id.in_(held), Job.status == JobStatus.DONE))
            if held and redone == len(held):
                took = time.monotonic() - killed_at
            time.sleep(0.1)
        engine.dispose()
        status = _wait(database_url, n, 90)
        assert status == {"done": n}, status
        _, per_design = _status(database_url)
        assert len(per_design) == n and set(per_design) == {1}
        assert held and took is not None and took < 15.0, f"{len(held)} held jobs redone {took} s after the kill"
        respawned = threading.Event()
        deadline = time.monotonic() + 60
        while not respawned.is_set() and time.monotonic() < deadline:
            live = _live(database_url, 2.0)
            if len(live) >= 2 and victim not in live:
                respawned.set()
            time.sleep(0.2)
        assert respawned.is_set(), log.read_text()[-3000:]
    finally:
        stop(workers)


def test_a_job_past_its_time_limit_fails_with_the_reason_and_the_worker_goes_on(sqlite_url: str,
                                                                                 tmp_path: Path) -> None:
    """A 3 s job limit: the physical pavilion (some 20 s along its gravity path) fails, each attempt cut at the
    limit, with the reason stored; the quick designs queued behind it are done (0.05 s each, 0.5 s
    the first in a fresh process: a 1 s limit failed one of them on a loaded machine)."""
    upgrade(sqlite_url)
    env = env_for(sqlite_url, KNITSHELL_JOB_TIMEOUT_SECONDS="3", KNITSHELL_MAX_ATTEMPTS="2",
                  KNITSHELL_CLAIM_BATCH="1")
    engine = create_engine(sqlite_url)
    with Session(engine) as s:
        from service.store.queue import enqueue

        slow = enqueue(s, preset("pavilion-2019").model_dump(mode="json")).id
        s.commit()
    _sweep(sqlite_url, "study-1-10", 4)
    log = tmp_path / "worker.log"
    worker = start(["worker", "--max-idle", "5"], env, log)
    try:
        status = _wait(sqlite_url, 5, 180)
        assert status == {"done": 4, "failed": 1}, status
        with Session(engine) as s:
            job = s.get(Job, slow)
            assert job.attempts == 2 and "time limit of 3 s" in (job.error or "")
        assert worker.wait(timeout=60) == 0
    finally:
        stop(worker)
        engine.dispose()


def test_the_memory_cap_turns_a_huge_allocation_into_a_memory_error() -> None:
    """worker_memory_mb caps a worker's address space: an allocation past it is a MemoryError (stored
    as the job's error by work_job), not a swapped or OOM-killed host."""
    code = ("import numpy as np\nfrom workers.loop import limit_memory\nlimit_memory(1024)\n"
            "try:\n    np.ones(2**31 // 8 * 2)\nexcept MemoryError:\n    print('MemoryError')\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=Path(__file__).resolve().parents[2])
    assert out.stdout.strip() == "MemoryError", out.stderr[-2000:]
