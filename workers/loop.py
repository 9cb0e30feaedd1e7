"""The worker: claim a batch under a lease, heartbeat, evaluate, store; stop cleanly on SIGTERM.

``run_worker`` is one process; ``run_workers`` starts N of them and waits. SIGTERM (or SIGINT)
lets the current job finish, gives the rest of the batch back to the queue and exits 0.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import socket
import threading
import time
import traceback
import uuid

from sqlalchemy.engine import Engine

from service.store import queue
from service.store.db import make_engine
from service.store.settings import Settings
from workers.task import run_design

__all__ = ["owner_id", "run_worker", "run_workers", "work_job"]


def owner_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


def work_job(engine: Engine, owner: str, job_id: int, design_id: int, settings: Settings,
             params: dict | None = None) -> bool:
    """Evaluate one claimed job and store the result (or the failure); True when stored done."""
    if params is None:
        params = queue.params_of(engine, [design_id])[design_id]
    try:
        row = run_design(params)
    except Exception as exc:  # noqa: BLE001 - stored as the job's error
        queue.fail(engine, owner, job_id, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}",
                   settings.max_attempts)
        return False
    return queue.complete(engine, owner, job_id, design_id, row)


def run_worker(settings: Settings, *, max_idle_seconds: float | None = None) -> int:
    """Work until stopped (or idle for ``max_idle_seconds``); returns the number of jobs done."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    engine = make_engine(settings.database_url)
    owner = owner_id()
    held: list[int] = []
    lock = threading.Lock()

    def beat() -> None:
        while not stop.wait(settings.heartbeat_seconds):
            with lock:
                ids = list(held)
            try:
                queue.heartbeat(engine, owner, ids, settings.lease_seconds)
                queue.seen(engine, owner)
            except Exception:  # noqa: BLE001 - a missed beat is retried; the lease is long
                pass

    queue.seen(engine, owner)
    threading.Thread(target=beat, daemon=True).start()
    done = 0
    idle_since = time.monotonic()
    while not stop.is_set():
        batch = queue.claim(engine, owner, settings.claim_batch, settings.lease_seconds)
        if not batch:
            if max_idle_seconds is not None and time.monotonic() - idle_since > max_idle_seconds:
                break
            stop.wait(settings.poll_seconds)
            continue
        idle_since = time.monotonic()
        with lock:
            held[:] = [j for j, _ in batch]
        params = queue.params_of(engine, [d for _, d in batch])
        for k, (job_id, design_id) in enumerate(batch):
            if stop.is_set():
                queue.release(engine, owner, [j for j, _ in batch[k:]])
                break
            done += work_job(engine, owner, job_id, design_id, settings, params[design_id])
            with lock:
                held[:] = [j for j, _ in batch[k + 1:]]
    stop.set()
    engine.dispose()
    return done


def _child(settings_json: str) -> None:
    run_worker(Settings.model_validate_json(settings_json))


def run_workers(settings: Settings, processes: int) -> None:
    """Start ``processes`` worker processes and wait; SIGTERM is passed on to each."""
    if processes <= 1:
        run_worker(settings)
        return
    ctx = mp.get_context("spawn")
    children = [ctx.Process(target=_child, args=(settings.model_dump_json(),)) for _ in range(processes)]
    for c in children:
        c.start()

    def forward(signum: int, _frame: object) -> None:
        for c in children:
            if c.pid is not None and c.is_alive():
                os.kill(c.pid, signal.SIGTERM)

    signal.signal(signal.SIGTERM, forward)
    signal.signal(signal.SIGINT, forward)
    for c in children:
        c.join()
