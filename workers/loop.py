"""The worker: claim a batch under a lease, heartbeat, evaluate, store; stop cleanly on SIGTERM.

``run_worker`` is one process; ``run_workers`` starts N of them, respawns any that dies and waits.
SIGTERM (or SIGINT) lets the current job finish (an export is given back at its next progress
report), gives the rest of the batch back to the queue and exits 0; a second signal while a job
runs stops it at once and gives it back too (its attempt not counted). A database that goes away
(a PostgreSQL restart, a SQLite write lock held past the busy timeout) does not stop a worker:
every database call is retried with jittered exponential backoff, and a result computed meanwhile
is stored when the database answers again, not computed twice.
"""

from __future__ import annotations

import importlib
import logging
import multiprocessing as mp
import os
import signal
import socket
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from functools import partial
from typing import Any, cast

from sqlalchemy.engine import Engine

from service.store import exports, queue
from service.store.db import make_engine
from service.store.jobs import EXPAND_BACKLOG, expand_sweeps
from service.store.settings import Settings
from workers.exports import work_export
from workers.resilience import (
    Backoff,
    JobTimeout,
    WorkerStopping,
    attempt,
    is_transient,
    limit_memory,
    lower_priority,
    retrying,
    time_limit,
)
from workers.task import run_design

__all__ = ["Backoff", "JobTimeout", "attempt", "claim_size", "evaluate_job", "evaluator", "is_transient",
           "limit_memory", "owner_id", "retrying", "run_worker", "run_workers", "time_limit", "work_job",
           "work_next_export"]

log = logging.getLogger("knitshell.worker")

WORKER_POOL = 2
"""PostgreSQL connections a worker process keeps: its claim loop and its heartbeat thread."""


def owner_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


def claim_size(settings: Settings, mean_seconds: float | None) -> int:
    """Jobs to claim next: ``claim_batch`` until a job time is known, then about ``claim_seconds``
    of work at the worker's mean job time, within 1 and ``max_claim_batch`` (never below
    ``claim_batch`` unless the maximum is)."""
    if mean_seconds is None:
        return min(settings.claim_batch, settings.max_claim_batch)
    wanted = int(settings.claim_seconds / max(mean_seconds, 1e-6))
    return max(1, min(settings.max_claim_batch, max(settings.claim_batch, wanted)))


def evaluator(settings: Settings) -> Callable[..., dict[str, Any]]:
    """The function the worker evaluates designs with (``settings.evaluator``, module:function)."""
    module, _, name = settings.evaluator.partition(":")
    if settings.evaluator == "workers.task:run_design":
        return run_design
    return cast(Callable[..., dict[str, Any]], getattr(importlib.import_module(module), name))


def evaluate_job(engine: Engine, owner: str, job_id: int, design_id: int, settings: Settings,
                 params: dict | None = None, stop: threading.Event | None = None,
                 evaluate: Callable[..., dict[str, Any]] | None = None,
                 gradients: list[str] | None = None) -> dict[str, Any] | None:
    """Evaluate one claimed job: its results row, or None when it failed (the failure is stored).
    ``evaluate``: the evaluation function, resolved once per batch (default: ``settings.evaluator``), called with
    ``gradients=`` when the job asked for them."""
    stop = stop or threading.Event()
    if params is None:
        found = retrying(lambda: queue.params_of(engine, [design_id]), stop, f"job {job_id}: read")
        if found is None:
            return None
        params = found[design_id]
    try:
        with time_limit(settings.job_timeout_seconds):
            run = evaluate or evaluator(settings)
            return run(params, gradients=gradients) if gradients else run(params)
    except (JobTimeout, Exception) as exc:  # noqa: BLE001 - stored as the job's error
        error = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, JobTimeout):  # a timeout's trace says only where the clock ran out
            error += f"\n{traceback.format_exc()}"
        retrying(lambda: queue.fail(engine, owner, job_id, error, settings.max_attempts), stop,
                 f"job {job_id}: store failure")
        return None


def work_job(engine: Engine, owner: str, job_id: int, design_id: int, settings: Settings,
             params: dict | None = None, stop: threading.Event | None = None) -> bool:
    """Evaluate one claimed job (with the gradients it asks for) and store the result (or the failure); True when
    stored done."""
    stop = stop or threading.Event()
    wanted = retrying(lambda: queue.gradients_wanted(engine, [job_id]), stop, f"job {job_id}: read") or {}
    row = evaluate_job(engine, owner, job_id, design_id, settings, params, stop, gradients=wanted.get(job_id))
    if row is None:
        return False
    return bool(retrying(lambda: queue.complete(engine, owner, job_id, design_id, row), stop,
                         f"job {job_id}: store result"))


def run_worker(settings: Settings, *, max_idle_seconds: float | None = None, owner: str | None = None) -> int:
    """Work until stopped (or idle for ``max_idle_seconds``); returns the number of jobs done."""
    stop = threading.Event()

    def on_signal(*_: object) -> None:
        if stop.is_set():  # the second: stop now (a third is ignored while the jobs are given back)
            for sig in (signal.SIGTERM, signal.SIGINT):
                signal.signal(sig, signal.SIG_IGN)
            raise WorkerStopping("a second stop signal")
        stop.set()

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_signal)
    limit_memory(settings.worker_memory_mb)
    lower_priority(settings.worker_nice)
    engine = make_engine(settings.database_url, pool_size=WORKER_POOL)
    owner = owner or owner_id()
    held: list[int] = []
    lock = threading.Lock()

    def beat() -> None:
        while not stop.wait(settings.heartbeat_seconds):
            with lock:
                ids = list(held)
            try:
                queue.heartbeat(engine, owner, [i for i in ids if i > 0], settings.lease_seconds)
                for export_id in (-i for i in ids if i < 0):  # an export in hand (held as -id)
                    exports.renew_export(engine, owner, export_id, settings.lease_seconds)
                queue.seen(engine, owner)
            except Exception:  # noqa: BLE001 - a missed beat is retried at the next one
                pass

    # seen from the start (a worker compiling its cache is a worker), heartbeating through the warm-up
    retrying(lambda: queue.seen(engine, owner), stop, "announce")
    threading.Thread(target=beat, daemon=True).start()
    if settings.warm_up:
        from core.engine.warm import warm_up

        warm_up()  # before the first claim: a cold compiled cache must not hold a leased batch
    try:
        done = _work(engine, owner, settings, stop, held, lock, max_idle_seconds)
    except WorkerStopping:
        with lock:
            ids = list(held)
        _give_back(engine, owner, ids)
        done = 0
    stop.set()
    engine.dispose()
    return done


def _give_back(engine: Engine, owner: str, held: list[int]) -> None:
    """Jobs (positive ids) and an export (a negative id) in hand when the worker was stopped at once: back to the
    queue, their attempts not counted."""
    try:
        queue.release(engine, owner, [i for i in held if i > 0])
        for export_id in (-i for i in held if i < 0):
            exports.release_export(engine, owner, export_id)
        log.info("stopped at once: %d jobs and exports given back to the queue", len(held))
    except Exception as exc:  # noqa: BLE001 - once the heartbeat stops they are reclaimed anyway
        log.warning("giving back on stop failed (%s): they return when this worker is seen dead", exc)


def _work(engine: Engine, owner: str, settings: Settings, stop: threading.Event, held: list[int],
          lock: threading.Lock, max_idle_seconds: float | None) -> int:
    """The claim loop of ``run_worker``."""
    done = 0
    idle_since = time.monotonic()
    backoff = Backoff()
    mean: float | None = None  # seconds a job of this worker takes, for the claim size
    exports_checked = 0.0
    exported = False  # the last thing done was an export: a design batch comes next, if one waits
    while not stop.is_set():
        if not exported and time.monotonic() - exports_checked >= settings.poll_seconds:
            # an export between design batches (a person waits for each), checked at most once a poll period
            exports_checked = time.monotonic()
            ok, worked = attempt(lambda: work_next_export(engine, owner, settings, stop, held, lock), stop,
                                 backoff, "claim an export")
            if ok and worked:
                idle_since = time.monotonic()
                exported = True
                continue
        exported = False
        size = claim_size(settings, mean)
        ok, batch = attempt(partial(queue.claim, engine, owner, size, settings.lease_seconds,
                                    settings.dead_after_seconds, settings.max_attempts), stop, backoff, "claim")
        if not ok:
            continue
        if not batch:
            ok, queued = attempt(lambda: expand_sweeps(engine, chunks=1, backlog=EXPAND_BACKLOG), stop, backoff,
                                 "expand a sweep")
            if ok and queued:
                continue  # an idle worker queues the next chunk of a sweep, then claims from it
            if max_idle_seconds is not None and time.monotonic() - idle_since > max_idle_seconds:
                break
            stop.wait(settings.poll_seconds)
            continue
        idle_since = time.monotonic()
        with lock:
            held[:] = [j for j, _ in batch]
        t0 = time.monotonic()
        done += _work_batch(engine, owner, settings, stop, held, lock, batch)
        per_job = (time.monotonic() - t0) / len(batch)
        mean = per_job if mean is None else 0.7 * mean + 0.3 * per_job
        # between batches, the next chunk of a sweep whose owner has few designs queued (a big sweep is
        # expanded as it is worked, and in turn with other owners')
        attempt(lambda: expand_sweeps(engine, chunks=1, backlog=EXPAND_BACKLOG), stop, backoff, "expand a sweep")
    return done


def _work_batch(engine: Engine, owner: str, settings: Settings, stop: threading.Event, held: list[int],
                lock: threading.Lock, batch: list[tuple[int, int]]) -> int:
    """Evaluate a claimed batch; results computed within ``store_every_seconds`` of the last store
    are stored together (their jobs stay leased, and heartbeated, until then)."""
    done = 0
    params = retrying(partial(queue.params_of, engine, [d for _, d in batch]), stop, "read batch") or {}
    wanted = retrying(partial(queue.gradients_wanted, engine, [j for j, _ in batch]), stop, "read batch") or {}
    pending: list[tuple[int, int, dict]] = []
    since = time.monotonic()
    evaluate = evaluator(settings)

    def store() -> None:
        nonlocal done, since
        if pending:
            stored = retrying(partial(queue.complete_many, engine, owner, list(pending)), stop, "store results")
            done += len(stored or [])
            pending.clear()
        since = time.monotonic()

    for k, (job_id, design_id) in enumerate(batch):
        if stop.is_set():
            store()
            try:
                queue.release(engine, owner, [j for j, _ in batch[k:]])
            except Exception as exc:  # noqa: BLE001 - once the heartbeat stops they are reclaimed
                log.warning("release on stop failed (%s): the jobs return when this worker is seen dead", exc)
            break
        row = evaluate_job(engine, owner, job_id, design_id, settings, params.get(design_id), stop, evaluate,
                           wanted.get(job_id))
        if row is not None:
            pending.append((job_id, design_id, row))
        if time.monotonic() - since >= settings.store_every_seconds:
            store()
        with lock:
            held[:] = [j for j, _, _ in pending] + [j for j, _ in batch[k + 1:]]
    store()
    with lock:
        held[:] = []
    return done


def work_next_export(engine: Engine, owner: str, settings: Settings, stop: threading.Event | None = None,
                     held: list[int] | None = None, lock: threading.Lock | None = None) -> bool:
    """Claim the next waiting export (within the service's cap) and compute it; True when one was
    claimed. ``held`` (the heartbeat's list) carries it as its negative id while it runs."""
    claimed = exports.claim_export(engine, owner, lease_seconds=settings.lease_seconds,
                                   dead_after_seconds=settings.dead_after_seconds, cap=settings.max_concurrent_exports,
                                   abandon_seconds=settings.export_abandon_seconds,
                                   max_attempts=settings.max_attempts, share=settings.export_share)
    if claimed is None:
        return False
    held, lock = (held if held is not None else []), lock or threading.Lock()
    with lock:
        held[:] = [-claimed[0]]
    try:
        work_export(engine, owner, settings, claimed, stop)
    finally:
        with lock:
            held[:] = []
    return True


def _child(settings_json: str) -> None:
    run_worker(Settings.model_validate_json(settings_json))


RESPAWN_QUIET_SECONDS = 10.0
"""A child that lived this long before dying is respawned at once; one that died sooner waits a
growing backoff (a crash loop does not spin)."""


def run_workers(settings: Settings, processes: int) -> None:
    """Start ``processes`` worker processes, respawn any that dies, and wait; SIGTERM is passed on."""
    if processes <= 1:
        run_worker(settings)
        return
    ctx = mp.get_context("spawn")
    stopping = threading.Event()

    def spawn() -> mp.process.BaseProcess:
        child = ctx.Process(target=_child, args=(settings.model_dump_json(),))
        child.start()
        return child

    children = [spawn() for _ in range(processes)]
    born = [time.monotonic()] * processes
    backoffs = [Backoff(first=1.0, cap=30.0) for _ in range(processes)]

    def forward(signum: int, _frame: object) -> None:
        stopping.set()
        for c in children:
            if c.pid is not None and c.is_alive():
                os.kill(c.pid, signal.SIGTERM)

    signal.signal(signal.SIGTERM, forward)
    signal.signal(signal.SIGINT, forward)
    while not stopping.is_set():
        for k, c in enumerate(children):
            if c.is_alive() or stopping.is_set():
                continue
            c.join()
            lived = time.monotonic() - born[k]
            wait = 0.0 if lived > RESPAWN_QUIET_SECONDS else backoffs[k].next()
            if lived > RESPAWN_QUIET_SECONDS:
                backoffs[k].reset()
            log.warning("worker process %s exited with code %s after %.0f s; respawning in %.1f s",
                        c.pid, c.exitcode, lived, wait)
            if stopping.wait(wait):
                break
            children[k] = spawn()
            born[k] = time.monotonic()
        stopping.wait(0.5)
    for c in children:
        c.join()
