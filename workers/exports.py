"""A worker's knit export: compute the files of a claimed export, report progress, store the file.

The export runs in the worker's main thread under ``export_timeout_seconds``, its knitout check on
one interpreter process (a worker is one core's work: the check does not take the cores of the
workers beside it); its progress goes to the row about once a second (the heartbeat thread renews
the lease meanwhile). Each report reads back when a client last asked for the export: after
``export_abandon_seconds`` without one the export stops, its knitout-interpreter processes killed,
and is stored as cancelled.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback

from sqlalchemy.engine import Engine

from core.knit.plan import KnitPlanError
from core.shell.design import Design
from service.export.bundle import NothingToShip, export_shell, formats_for, package
from service.store import exports
from service.store.models import ExportStatus
from service.store.settings import Settings
from workers.resilience import JobTimeout, is_transient, retrying, time_limit

__all__ = ["ExportAbandoned", "work_export"]

log = logging.getLogger("knitshell.worker")

REPORT_SECONDS = 1.0
"""Progress is written at most this often."""


class ExportAbandoned(Exception):  # noqa: N818 - named for what happened
    """Nobody waits for the export any more (or another worker holds it now)."""


class WorkerStopped(Exception):  # noqa: N818 - named for what happened
    """The worker was asked to stop while it computed the export: it goes back to the queue."""


class _Reporter:
    """The export's ``progress``: at most once a second, renew the lease and record the progress;
    raise ExportAbandoned when no client asked for the export lately or the lease is lost, and
    WorkerStopped once the worker is asked to stop (the knitout check's processes are killed)."""

    def __init__(self, engine: Engine, owner: str, export_id: int, settings: Settings,
                 stop: threading.Event | None = None) -> None:
        self.engine, self.owner, self.export_id, self.settings = engine, owner, export_id, settings
        self.stop = stop or threading.Event()
        self.last = 0.0

    def __call__(self, fraction: float, stage: str) -> None:
        if self.stop.is_set():
            raise WorkerStopped("the worker is stopping")
        now = time.monotonic()
        if now - self.last < REPORT_SECONDS and fraction < 1.0:
            return
        self.last = now
        try:
            wanted = exports.renew_export(self.engine, self.owner, self.export_id, self.settings.lease_seconds,
                                          progress=fraction, stage=stage)
        except Exception as exc:  # a progress report missed is not a reason to stop
            if not is_transient(exc):
                raise
            return
        if wanted is None:
            raise ExportAbandoned("another worker holds this export now (this one's lease ran out)")
        idle = time.time() - wanted
        limit = self.settings.export_abandon_seconds
        if idle > limit:
            raise ExportAbandoned(f"cancelled: no client asked about it for {idle:.0f} s "
                                  f"(KNITSHELL_EXPORT_ABANDON_SECONDS {limit:g})")


def work_export(engine: Engine, owner: str, settings: Settings, claimed: tuple[int, int, exports.ExportOptions],
                stop: threading.Event | None = None) -> bool:
    """Compute and store one claimed export; True when its file was stored."""
    stop = stop or threading.Event()
    export_id, shell_id, options = claimed
    params = retrying(lambda: exports.design_of_shell(engine, shell_id), stop, f"export {export_id}: read")
    if params is None:
        retrying(lambda: exports.fail_export(engine, owner, export_id, f"shell {shell_id} has no design"), stop,
                 f"export {export_id}: store failure")
        return False
    progress = _Reporter(engine, owner, export_id, settings, stop)
    name = f"shell-{shell_id}"
    status, error = ExportStatus.FAILED, ""
    try:
        with time_limit(settings.export_timeout_seconds, "export", "KNITSHELL_EXPORT_TIMEOUT_SECONDS"):
            design = Design.model_validate(options.design(params))
            result = export_shell(design, formats_for(options.format, options.dat),
                                  sections={options.section} if options.section else None,
                                  validate={"auto": None, "true": True, "false": False}[options.validate],
                                  name=name, progress=progress, processes=1)
            pkg = package(result, options.format, name)
    except WorkerStopped:
        log.info("export %s given back to the queue: the worker is stopping", export_id)
        retrying(lambda: exports.release_export(engine, owner, export_id), threading.Event(),
                 f"export {export_id}: give back")
        return False
    except ExportAbandoned as exc:
        status, error = ExportStatus.CANCELLED, str(exc)
    except KnitPlanError as exc:
        error = f"the shell cannot be knitted on its machine profile: {exc}"
    except NothingToShip as exc:
        error = f"no {options.format} file could be written: {exc}"
    except (JobTimeout, Exception) as exc:  # noqa: BLE001 - stored as the export's error
        error = f"{type(exc).__name__}: {exc}"
        if not isinstance(exc, JobTimeout):
            error += f"\n{traceback.format_exc()}"
    else:
        if len(pkg.content) > settings.max_export_bytes:
            error = (f"the file is {len(pkg.content)} bytes, past the cache's limit of {settings.max_export_bytes} "
                     "(KNITSHELL_MAX_EXPORT_BYTES): ask for one section or one format, or use `knitshell export`")
        else:
            return bool(retrying(lambda: exports.complete_export(
                engine, owner, export_id, filename=pkg.filename, media_type=pkg.media_type, content=pkg.content,
                check=pkg.check, cap_bytes=settings.export_cache_bytes), stop, f"export {export_id}: store file"))
    log.info("export %s %s: %s", export_id, status.value, error.splitlines()[0] if error else "")
    retrying(lambda: exports.fail_export(engine, owner, export_id, error, status=status), stop,
             f"export {export_id}: store {status.value}")
    return False
