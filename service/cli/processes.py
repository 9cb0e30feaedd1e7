"""Long-running processes: the API server, workers, campaign drivers, and ``run`` (all of them)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from service.cli.common import database, fail, out, stop_before_start

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

__all__ = ["driver", "run", "serve", "warm", "worker"]

DEMO_VARY = {"wale_stretch": [1.9, 2.3], "footprint_contraction": [0.5, 0.7]}
"""The demo sweep ``run`` queues on a fresh database, around pavilion-2019-linear."""


def serve(host: str = "127.0.0.1", port: int = 8000,
          access_log: Annotated[bool, typer.Option(help="log every request (the dashboard polls every 3 s)")]
          = False) -> None:
    """Run the HTTP API (uvicorn). A port already in use exits 1 with the reason."""
    import uvicorn

    from service.api.main import create_app

    _port_free(host, port)
    _fixed_mmap_threshold()
    # a stop waits this long for open connections (a slow download) before it closes them
    uvicorn.run(create_app(), host=host, port=port, log_level="info", access_log=access_log,
                timeout_graceful_shutdown=int(GRACE_SECONDS / 3))


MMAP_THRESHOLD = 128 * 2**10
"""glibc's default threshold above which an allocation is its own mapping, returned to the system when freed."""


def _fixed_mmap_threshold() -> None:
    """Keep glibc's mmap threshold at its default instead of letting it grow (it rises to the size of each large
    block freed, after which a download's 256 KiB pieces come from the threads' heaps and stay there: 16 slow
    downloads of a 19 MB export on SQLite held +187 MB; with the threshold fixed, +65 MB at peak, +36 MB
    after). Not glibc: nothing to do."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        libc.mallopt(-3, MMAP_THRESHOLD)  # M_MMAP_THRESHOLD (malloc.h): setting it ends the dynamic threshold
    except (OSError, AttributeError):
        pass


def _port_free(host: str, port: int) -> None:
    """Exit 1 naming the port when another process listens on it (a server answering there is someone else's)."""
    import socket

    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds: TIME_WAIT is no clash
        try:
            probe.bind((host, port))
        except OSError as exc:
            fail(f"port {port} on {host} is taken ({exc.strerror}): another server is there; choose another "
                 f"with --port (make run PORT={port + 100})", code=1)


def _listening(host: str, port: int, server: subprocess.Popen[bytes], seconds: float = 120.0) -> None:
    """Wait until the API server accepts connections; exit with its code when it dies first."""
    import socket

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        code = server.poll()
        if code is not None:
            fail(f"the API server exited with {code} before it listened on {host}:{port}", code=code or 1)
        try:
            socket.create_connection((host, port), timeout=1.0).close()
            return
        except OSError:
            time.sleep(0.2)
    fail(f"the API server did not listen on {host}:{port} within {seconds:.0f} s", code=1)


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


def run(host: str = "127.0.0.1", port: int = 8000, workers: int = 2, demo: int = 256,
        access_log: Annotated[bool, typer.Option(help="log every request")] = False) -> None:
    """The main job: migrate, start the API, workers and a campaign driver, queue a demo sweep on first start.
    The addresses are printed once the API listens; a port in use exits 1 before anything starts."""
    from sqlalchemy.orm import Session

    from service.store.jobs import submit_sweep, sweep_count
    from service.store.requests import design_from_request

    _port_free(host, port)
    settings, engine = database()
    with Session(engine) as session:
        key, kept = _local_key(session, settings.data_dir)
        if demo and not sweep_count(session):
            base = design_from_request(None, "pavilion-2019-linear", None)
            sweep = submit_sweep(session, base, DEMO_VARY, "sobol", demo, 1, settings.max_sweep_points)
            out.print(f"queued demo sweep {sweep.id} ({sweep.n} designs around pavilion-2019-linear)")
        session.commit()
    exe = [sys.executable, "-m", "service.cli"]
    serve_args = [*exe, "serve", "--host", host, "--port", str(port), *(["--access-log"] if access_log else [])]
    procs = [_spawn(serve_args)]
    _listening(host, port, procs[0])
    procs += [_spawn([*exe, "worker", "--processes", str(workers)]), _spawn([*exe, "driver"])]
    url = f"http://{host}:{port}"
    out.print(f"[bold]Dashboard  {url}/[/bold]\nAPI docs   {url}/docs  (ReDoc {url}/redoc)\n"
              f"Catalog    {url}/api/v1/shells   health {url}/health\n"
              f"Data       {settings.sqlite_path or 'the database at KNITSHELL_DATABASE_URL'}\n"
              f"API key    {key}  ({'kept in' if kept else 'new, kept in'} {settings.data_dir / KEY_FILE})\n"
              "Ctrl-C stops everything.", highlight=False, soft_wrap=True)
    _supervise(procs)


KEY_FILE = "local-api-key"
"""The write key ``run`` keeps in the data folder (mode 0600) and reuses while the catalog knows it."""


def _local_key(session: Session, data_dir: Path) -> tuple[str, bool]:
    """The local write key: the one kept in ``data_dir`` while it is live in this catalog, else a new one kept
    there. (key, whether it was kept from before)."""
    from service.store.auth import check_key, create_key

    path = data_dir / KEY_FILE
    try:
        kept = path.read_text().strip()
    except OSError:
        kept = ""
    if kept and check_key(session, kept, "write"):
        return kept, True
    key = create_key(session, "make-run")
    data_dir.mkdir(parents=True, exist_ok=True)
    path.touch(mode=0o600)
    path.chmod(0o600)
    path.write_text(key + "\n")
    return key, False


GRACE_SECONDS = 30.0
"""How long ``run`` gives its children to stop: a SIGTERM (the current job finishes, an export goes back to the
queue), at half of it a second (the job is given back too), at the end SIGKILL to each child's whole process
group (the knitout interpreter's processes, anything left)."""


def _spawn(args: list[str]) -> subprocess.Popen[bytes]:
    """A child in a process group of its own: the terminal's Ctrl-C reaches only the supervisor, which stops
    the children in order, and a stop can reach every process a child started."""
    return subprocess.Popen(args, start_new_session=True)


def _name(proc: subprocess.Popen[bytes]) -> str:
    args = proc.args
    return " ".join(map(str, args[3:5])) if isinstance(args, list) else str(args)


def _supervise(procs: list[subprocess.Popen[bytes]]) -> None:
    """Wait until SIGINT/SIGTERM, respawning any child that dies, the API server included (with a growing
    pause when it dies young). Then stop them all within :data:`GRACE_SECONDS`."""
    signals = 0

    def stop(*_: object) -> None:
        nonlocal signals
        signals += 1

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    born = [time.monotonic()] * len(procs)
    pause = [1.0] * len(procs)
    while not signals:
        for k, proc in enumerate(procs):
            code = proc.poll()
            if code is None or signals:
                continue
            young = time.monotonic() - born[k] < 10.0
            out.print(f"[yellow]knitshell {_name(proc)} exited with {code}; restarting[/yellow]", highlight=False)
            if young:
                time.sleep(pause[k])
                pause[k] = min(30.0, 2 * pause[k])
            else:
                pause[k] = 1.0
            procs[k] = _spawn(list(map(str, proc.args)) if isinstance(proc.args, list) else [str(proc.args)])
            born[k] = time.monotonic()
        time.sleep(0.5)
    out.print("stopping: the API, the workers and the driver (a job in hand finishes or goes back to the queue)")
    _stop_all(procs, lambda: signals)


def _stop_all(procs: list[subprocess.Popen[bytes]], count: Callable[[], int]) -> None:
    """SIGTERM to each child; a second at half the grace period (or a second Ctrl-C); SIGKILL to every process
    of their groups at its end (or a third Ctrl-C). Never raises: the supervisor exits cleanly."""
    start = time.monotonic()
    for p in procs:
        _send(p, signal.SIGTERM)
    second = False
    while any(p.poll() is None for p in procs):
        elapsed = time.monotonic() - start
        if elapsed > GRACE_SECONDS or count() >= 3:
            break
        if not second and (elapsed > GRACE_SECONDS / 2 or count() >= 2):
            second = True
            for p in procs:
                _send(p, signal.SIGTERM)
        time.sleep(0.1)
    left = [p for p in procs if p.poll() is None]
    for p in procs:  # the leaders, and whatever they started that outlived them
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    for p in procs:
        p.wait()
    if left:
        out.print(f"[yellow]killed after {GRACE_SECONDS:g} s: {', '.join(_name(p) for p in left)}[/yellow]",
                  highlight=False)


def _send(proc: subprocess.Popen[bytes], sig: int) -> None:
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass
