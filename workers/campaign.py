"""The campaign driver: a worker role that runs a campaign's search (``core.explore.optimizer``) and turns
its points into jobs of the shared queue, so any worker on any host evaluates them.

A driver claims a campaign under a lease (queued, or running with an expired lease: a killed
driver's campaign is picked up by the next), heartbeats it, and saves RBFOpt's state after every
iteration. Each evaluation is one ``campaign_evaluations`` row, unique per design: a resumed
search that asks for a point again is answered from that row, or from the job already queued for
it, never computed twice. Points already in the catalog complete at once (``queue.enqueue``);
objectives that read only fabrication metrics are computed here, without form-finding or jobs.
While it waits, the driver works queued jobs itself, so a campaign also runs with no workers.
"""

from __future__ import annotations

import logging
import threading
import time
from enum import StrEnum
from typing import Any

from pydantic import ValidationError
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from core.explore.objective import FAILED, CampaignSpec, apply_point, invalid_score, needs_form, point_of, score
from core.explore.optimizer import Point, search
from core.shell.design import Design as DesignModel
from core.shell.evaluation import Compute, evaluate
from service.store import driving, queue
from service.store.db import error_text
from service.store.models import (
    CampaignStatus,
    EvaluationStatus,
    JobStatus,
    WorkerRole,
)
from service.store.requests import design_from_request
from service.store.settings import Settings
from workers.loop import owner_id, work_job
from workers.resilience import Backoff, attempt, is_transient, lower_priority

__all__ = ["CampaignCancelled", "drive", "run_drivers"]


class DriveOutcome(StrEnum):
    """How one ``drive`` ended: the campaign's final status, or released (the driver was stopped
    and handed it back) or missing (the row is gone)."""

    QUEUED = CampaignStatus.QUEUED.value
    RUNNING = CampaignStatus.RUNNING.value
    DONE = CampaignStatus.DONE.value
    FAILED = CampaignStatus.FAILED.value
    CANCELLED = CampaignStatus.CANCELLED.value
    RELEASED = "released"
    MISSING = "missing"
    INTERRUPTED = "interrupted"
    """The database went away mid-run: the campaign stays running under this driver, which takes it
    up again (from its saved state) when the database answers."""


class CampaignCancelled(Exception):
    pass


class DriverStopping(Exception):
    """SIGTERM: the driver hands the campaign back (its state is saved) and exits."""


STOP = threading.Event()
log = logging.getLogger("knitshell.driver")


def _raw_params(base: dict[str, Any], point: Point) -> dict[str, Any]:
    """The parameters a point asks for, even when they make no valid design (stored as failed)."""
    try:
        return apply_point(base, point)
    except ValueError:
        return {**base, **point}


def _same_design(a: dict[str, Any], b: dict[str, Any]) -> bool:
    return queue.canonical(a) == queue.canonical(b)


class _Driver:
    def __init__(self, engine: Engine, campaign_id: int, owner: str, settings: Settings) -> None:
        self.engine, self.cid, self.owner, self.settings = engine, campaign_id, owner, settings
        spec, self.state, self.key_id = driving.campaign_row(engine, campaign_id)
        self.spec = CampaignSpec.model_validate(spec)
        self.base = design_from_request(self.spec.design, self.spec.preset, self.spec.overrides)
        self.base_params = self.base.model_dump(mode="json")
        self.form = needs_form(self.spec) or self.spec.method == "gradient"  # its gradients are the form's
        self.gradients = list(self.spec.bounds()) if self.spec.method == "gradient" else None
        self.bed = self.base.machine.bed_width
        self.last_seen = -1e9

    # ---------------------------------------------------------------- lease and bookkeeping
    def beat(self) -> None:
        if STOP.is_set():
            raise DriverStopping
        if not driving.renew_lease(self.engine, self.cid, self.owner, self.settings.lease_seconds):
            raise CampaignCancelled(f"campaign {self.cid} was cancelled or taken over")
        if time.monotonic() - self.last_seen > self.settings.heartbeat_seconds:
            queue.seen(self.engine, self.owner, WorkerRole.DRIVER)
            self.last_seen = time.monotonic()

    def save_state(self, state: bytes) -> None:
        driving.save_state(self.engine, self.cid, self.owner, state)

    # ---------------------------------------------------------------- evaluation
    def params_of(self, point: Point) -> tuple[dict[str, Any] | None, str | None]:
        try:
            return DesignModel(**apply_point(self.base_params, point)).model_dump(mode="json"), None
        except (ValidationError, ValueError) as exc:
            first = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
            return None, first

    def evaluate(self, points: list[Point]) -> list[float]:
        """Values of a batch: recorded ones at once, the rest as jobs (or here, fabrication only)."""
        self.beat()
        pending: dict[int, tuple[int, Point, int]] = {}  # index -> (design_id, point, job_id)
        values: dict[int, float] = {}
        with driving.write(self.engine) as s:
            for k, p in enumerate(points):
                params, error = self.params_of(p)
                raw_params = params if params is not None else _raw_params(self.base_params, p)
                design_id = queue.design_row_id(s, raw_params)
                old = driving.evaluation_of(s, self.cid, design_id)
                if old is not None:
                    if old.status != EvaluationStatus.PENDING:
                        values[k] = old.value
                    else:
                        pending[k] = (design_id, p, int(old.job_id or 0))
                    continue
                if params is None:
                    job = queue.enqueue_invalid(s, raw_params, error or "not a valid design", key_id=self.key_id)
                    job.campaign_id = self.cid
                    value = invalid_score(self.spec, p)  # a slope back towards valid designs
                    self._record(s, design_id, job.id, p, value, None, "invalid")
                    values[k] = value
                elif not self.form:
                    metrics = evaluate(DesignModel(**params), compute=Compute.FABRICATION).metrics
                    value, raw = score(self.spec, metrics, self.bed)
                    self._record(s, design_id, None, p, value, raw, EvaluationStatus.DONE)
                    values[k] = value
                else:
                    # the owner's key: its evaluations count against that key's waiting quota
                    job = queue.enqueue(s, params, campaign_id=self.cid, priority=1, key_id=self.key_id,
                                        gradients=self.gradients)
                    self._record(s, design_id, job.id, p, FAILED, None, EvaluationStatus.PENDING)
                    pending[k] = (design_id, p, job.id)
        while pending:
            finished = self._collect(pending)
            for k, value in finished.items():
                values[k] = value
                del pending[k]
            if pending and not self._help():
                time.sleep(self.settings.poll_seconds / 5)
            self.beat()
        return [values[k] for k in range(len(points))]

    def differentiate(self, point: Point) -> tuple[float, dict[str, Any] | None, dict[str, Any] | None]:
        """The 'gradient' method's evaluation: the point's value (a job that also differentiates its form, or the
        recorded evaluation), with its metrics and their gradients as the worker stored them."""
        value = self.evaluate([point])[0]
        params, _ = self.params_of(point)
        if params is None or self.gradients is None:
            return value, None, None
        metrics, payload = driving.outcome_with_gradients(self.engine, queue.design_hash(params),
                                                          queue.gradient_key(self.gradients))
        gradient = None if payload is None or "error" in payload else payload.get("gradient")
        return value, metrics, gradient

    def _record(self, s: Session, design_id: int, job_id: int | None, point: Point, value: float,
                raw: float | None, status: str) -> None:
        driving.record_evaluation(s, self.cid, design_id, job_id, point, value, raw, status)

    def _collect(self, pending: dict[int, tuple[int, Point, int]]) -> dict[int, float]:
        out: dict[int, float] = {}
        with driving.write(self.engine) as s:
            for k, (design_id, _, job_id) in pending.items():
                status, metrics = driving.job_outcome(s, job_id, design_id)
                if status == JobStatus.DONE:
                    value, raw = score(self.spec, metrics, self.bed)
                    state = EvaluationStatus.DONE
                elif status in (JobStatus.FAILED, JobStatus.CANCELLED):
                    value, raw, state = FAILED, None, EvaluationStatus.FAILED
                else:
                    continue
                driving.finish_evaluation(s, self.cid, design_id, value, raw, state)
                out[k] = value
        return out

    def _help(self) -> bool:
        """Work one queued job while waiting (any job: the queue is shared)."""
        batch = queue.claim(self.engine, self.owner, 1, self.settings.lease_seconds,
                            self.settings.dead_after_seconds)
        for job_id, design_id in batch:
            work_job(self.engine, self.owner, job_id, design_id, self.settings, stop=STOP)
        return bool(batch)

    # ---------------------------------------------------------------- the run
    def known(self) -> list[tuple[Point, float]]:
        """Catalog shells that differ from the base design only in the variables (RBFOpt seeds)."""
        if not self.spec.seed_from_catalog or self.spec.method != "rbfopt":
            return []
        names = list(self.spec.bounds())
        out: list[tuple[Point, float]] = []
        lo_hi = self.spec.bounds()
        for params, metrics in driving.catalog_designs(self.engine):
            point = point_of(params, names)
            if point is None or not _same_design(apply_point(self.base_params, point), params):
                continue  # differs from the base in more than the variables
            if all(lo <= point[n] <= hi for n, (lo, hi, _) in lo_hi.items()):
                out.append((point, score(self.spec, metrics, self.bed)[0]))
            if len(out) >= 100:
                break
        return out

    def run(self) -> None:
        target = 0.0 if self.spec.objective == "paper" else None
        result = search(self.spec, self.evaluate, state=self.state, on_state=self.save_state, known=self.known(),
                        target=target, differentiate=self.differentiate)
        driving.finish_campaign(self.engine, self.cid, self.owner,
                                f"stopped: {result.stopped}; best value {result.best_value:.6g}")


def drive(engine: Engine, campaign_id: int, owner: str, settings: Settings) -> DriveOutcome:
    """Run one claimed campaign to its end; returns its final status."""
    try:
        _Driver(engine, campaign_id, owner, settings).run()
    except CampaignCancelled:
        return DriveOutcome.CANCELLED
    except DriverStopping:
        driving.release_campaign(engine, campaign_id, owner)
        return DriveOutcome.RELEASED
    except Exception as exc:  # noqa: BLE001 - stored with the campaign
        if is_transient(exc):
            log.warning("campaign %s: database unavailable (%s); it stays with this driver", campaign_id,
                        error_text(exc))
            return DriveOutcome.INTERRUPTED
        driving.fail_campaign(engine, campaign_id, f"{type(exc).__name__}: {exc}")
        return DriveOutcome.FAILED
    status = driving.status_of(engine, campaign_id)
    return DriveOutcome(status) if status is not None else DriveOutcome.MISSING


def run_drivers(settings: Settings, *, max_idle_seconds: float | None = None,
                campaign_id: int | None = None) -> int:
    """Drive campaigns until stopped or idle; returns how many ended."""
    import signal

    from service.store.db import make_engine

    stop = STOP
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    lower_priority(settings.worker_nice)  # a driver's searches are background work, like the workers' designs
    engine = make_engine(settings.database_url)
    owner = owner_id()
    ended = 0
    idle_since = time.monotonic()

    def announce() -> None:  # seen while idle, searching or waiting alike: its campaign is not taken
        while True:
            try:
                queue.seen(engine, owner, WorkerRole.DRIVER)
            except Exception:  # noqa: BLE001 - retried at the next beat
                pass
            if stop.wait(settings.heartbeat_seconds):
                return

    threading.Thread(target=announce, daemon=True).start()
    backoff = Backoff()
    while not stop.is_set():
        ok, cid = attempt(lambda: driving.claim_campaign(engine, owner, settings.lease_seconds, campaign_id,
                                                 settings.dead_after_seconds), stop, backoff, "claim a campaign")
        if not ok:
            continue
        if cid is None:
            if max_idle_seconds is not None and time.monotonic() - idle_since > max_idle_seconds:
                break
            stop.wait(settings.poll_seconds)
            continue
        outcome = drive(engine, cid, owner, settings)
        if outcome is DriveOutcome.INTERRUPTED:
            stop.wait(backoff.next())
            continue
        backoff.reset()
        ended += 1
        idle_since = time.monotonic()
        if campaign_id is not None:
            break
    engine.dispose()
    return ended
