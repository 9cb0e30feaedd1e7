"""Long-running processes: the API server, workers, campaign drivers, and ``run`` (all of them)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import Annotated

import typer

from service.cli.common import database, out, stop_before_start

__all__ = ["driver", "run", "serve", "warm", "worker"]

DEMO_VARY = {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]}
"""The demo sweep ``run`` queues on a fresh database, around pavilion-2019-linear."""


def serve(host: str = "127.0.0.1", port: int = 8000) -> None:
    """Run the HTTP API (uvicorn)."""
    import uvicorn

    from service.api.main import create_app

    uvicorn.run(create_app(), host=host, port=port, log_level="info")


def worker(processes: Annotated[int, typer.Option(min=1, max=64)] = 1,
           max_idle: Annotated[float | None, typer.Option(help="exit after this many idle seconds")] = None) -> None:
    """Run worker processes against KNITSHELL_DATABASE_URL."""
    # one process per core does the parallelism: BLAS threads inside each would oversubscribe
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    early = stop_before_start()
    from service.store.settings import get_settings
    from workers.loop import run_worker, run_workers

    if early.is_set():
        return  # stopped while starting: nothing claimed
    if processes == 1:
        run_worker(get_settings(), max_idle_seconds=max_idle)
    else:
        run_workers(get_settings(), processes)


def warm() -> None:
    """Compile the engine's kernels into the cache now (``make`` runs it; a worker runs it before its
    first claim): about 25 s on a fresh install, under a second once cached."""
    from core.engine.warm import warm_up

    out.print(f"compiled kernels ready in {warm_up():.1f} s")


def driver(max_idle: Annotated[float | None, typer.Option(help="exit after this many idle seconds")] = None) -> None:
    """Run a campaign driver (a worker role): claims campaigns, asks RBFOpt for points, queues them."""
    early = stop_before_start()
    from workers.campaign import run_drivers

    settings, _ = database()
    if early.is_set():
        return  # stopped while starting: nothing claimed
    run_drivers(settings, max_idle_seconds=max_idle)


def run(host: str = "127.0.0.1", port: int = 8000, workers: int = 2, demo: int = 300) -> None:
    """The main job: migrate, start the API, workers and a campaign driver, queue a demo sweep on first start."""
    from sqlalchemy.orm import Session

    from service.store.auth import create_key
    from service.store.jobs import submit_sweep, sweep_count
    from service.store.requests import design_from_request

    settings, engine = database()
    with Session(engine) as session:
        key = create_key(session, "make-run")
        if demo and not sweep_count(session):
            base = design_from_request(None, "pavilion-2019-linear", None)
            sweep = submit_sweep(session, base, DEMO_VARY, "sobol", demo, 1, settings.max_sweep_points)
            out.print(f"queued demo sweep {sweep.id} ({sweep.n} designs around pavilion-2019-linear)")
        session.commit()
    exe = [sys.executable, "-m", "service.cli"]
    procs = [subprocess.Popen([*exe, "serve", "--host", host, "--port", str(port)]),
             subprocess.Popen([*exe, "worker", "--processes", str(workers)]),
             subprocess.Popen([*exe, "driver"])]
    out.print(f"API http://{host}:{port}/docs  catalog http://{host}:{port}/api/v1/shells  "
              f"health http://{host}:{port}/health\nAPI key (shown once): {key}\nCtrl-C stops everything.")
    _supervise(procs)


def _supervise(procs: list[subprocess.Popen[bytes]]) -> None:
    """Wait until SIGINT/SIGTERM, respawning a worker or driver process that dies (with a growing
    pause when it dies young); the API server's exit stops everything. Then stop them all."""
    stopping = False

    def stop(*_: object) -> None:
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    born = [time.monotonic()] * len(procs)
    pause = [1.0] * len(procs)
    while not stopping and procs[0].poll() is None:
        for k in range(1, len(procs)):
            code = procs[k].poll()
            if code is None or stopping:
                continue
            young = time.monotonic() - born[k] < 10.0
            args = procs[k].args
            name = " ".join(map(str, args[3:])) if isinstance(args, list) else str(args)
            out.print(f"[yellow]knitshell {name} exited with {code}; restarting[/yellow]")
            if young:
                time.sleep(pause[k])
                pause[k] = min(30.0, 2 * pause[k])
            else:
                pause[k] = 1.0
            procs[k] = subprocess.Popen(procs[k].args)
            born[k] = time.monotonic()
        time.sleep(0.5)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        p.wait(timeout=60)
