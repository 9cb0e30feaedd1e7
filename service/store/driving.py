"""The campaign driver's queries: the lease (claim, beat, release), the search state, the evaluations
and what the catalog already knows. The driver's loop (``workers/campaign.py``) holds no SQL."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import func, or_, select, update
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from core.versions import SOLVER_VERSION
from service.store.models import (
    Campaign,
    CampaignEvaluation,
    CampaignStatus,
    Design,
    EvaluationStatus,
    Gradient,
    Job,
    JobStatus,
    Result,
    Worker,
)

__all__ = [
    "campaign_row", "catalog_designs", "claim_campaign", "evaluation_of", "fail_campaign", "finish_campaign",
    "finish_evaluation", "job_outcome", "outcome_with_gradients", "record_evaluation", "release_campaign",
    "renew_lease", "save_state", "status_of", "write",
]

CATALOG_SEEDS = 20_000
"""Catalog rows at most that a driver reads for seeds of its search."""


@contextmanager
def write(engine: Engine) -> Iterator[Session]:
    """A write transaction; on SQLite it takes the write lock up front (BEGIN IMMEDIATE), so a
    read-then-write never fails with "database is locked" beside the workers."""
    with Session(engine) as s, s.begin():
        s.connection(execution_options={"immediate": True})
        yield s


def claim_campaign(engine: Engine, owner: str, lease: float, campaign_id: int | None = None,
                   dead_after: float | None = None) -> int | None:
    """Take a campaign that has no live driver (queued; or running with its lease expired, its driver
    not seen for ``dead_after`` seconds, or this driver's own after an interruption); its id, or None."""
    now = time.time()
    dead = now - (dead_after if dead_after is not None else lease)
    with write(engine) as session:
        gone = select(Worker.owner).where(Worker.last_seen < dead)
        q = select(Campaign.id).where(
            or_(Campaign.status == CampaignStatus.QUEUED,
                (Campaign.status == CampaignStatus.RUNNING)
                & or_(Campaign.driver_expires.is_(None), Campaign.driver_expires < now,
                      Campaign.driver_owner == owner, Campaign.driver_owner.in_(gone))))
        if campaign_id is not None:
            q = q.where(Campaign.id == campaign_id)
        if engine.dialect.name == "postgresql":
            q = q.with_for_update(skip_locked=True)
        found = session.scalar(q.order_by(Campaign.id).limit(1))
        if found is None:
            return None
        session.execute(update(Campaign).where(Campaign.id == found).values(
            status=CampaignStatus.RUNNING, driver_owner=owner, driver_expires=now + lease,
            updated_at=datetime.now(UTC)))
        return int(found)


def campaign_row(engine: Engine, campaign_id: int) -> tuple[dict[str, Any], bytes | None, int | None]:
    """(spec, saved search state, owner key id) of a campaign."""
    with Session(engine) as s:
        row = s.get(Campaign, campaign_id)
        assert row is not None
        return row.spec, row.state, row.key_id


def renew_lease(engine: Engine, campaign_id: int, owner: str, lease_seconds: float) -> bool:
    """Extend ``owner``'s lease; False when the campaign was cancelled or taken over."""
    with write(engine) as s:
        row = s.get(Campaign, campaign_id)
        if row is None or row.status == CampaignStatus.CANCELLED or row.driver_owner != owner:
            return False
        row.driver_expires = time.time() + lease_seconds
        row.updated_at = datetime.now(UTC)
        return True


def save_state(engine: Engine, campaign_id: int, owner: str, state: bytes) -> None:
    with write(engine) as s:
        s.execute(update(Campaign).where(Campaign.id == campaign_id, Campaign.driver_owner == owner)
                  .values(state=state, updated_at=datetime.now(UTC)))


def evaluation_of(s: Session, campaign_id: int, design_id: int) -> CampaignEvaluation | None:
    return s.scalar(select(CampaignEvaluation).where(CampaignEvaluation.campaign_id == campaign_id,
                                                     CampaignEvaluation.design_id == design_id))


def record_evaluation(s: Session, campaign_id: int, design_id: int, job_id: int | None, point: dict[str, float],
                      value: float, raw: float | None, status: str) -> None:
    """A new evaluation row (the next in the campaign's sequence); a finished one counts in its progress."""
    seq = (s.scalar(select(func.max(CampaignEvaluation.seq)).where(CampaignEvaluation.campaign_id == campaign_id))
           or 0) + 1
    s.add(CampaignEvaluation(campaign_id=campaign_id, seq=seq, design_id=design_id, job_id=job_id, point=point,
                             value=value, raw=raw, status=status))
    s.flush()
    if status != EvaluationStatus.PENDING:
        _progress(s, campaign_id, value, design_id)


def finish_evaluation(s: Session, campaign_id: int, design_id: int, value: float, raw: float | None,
                      status: str) -> None:
    """A pending evaluation's value, once its job ended."""
    ev = evaluation_of(s, campaign_id, design_id)
    assert ev is not None
    ev.value, ev.raw, ev.status = value, raw, status
    _progress(s, campaign_id, value, design_id)


def _progress(s: Session, campaign_id: int, value: float, design_id: int) -> None:
    row = s.get(Campaign, campaign_id)
    assert row is not None
    row.evaluations = (s.scalar(select(func.count()).select_from(CampaignEvaluation).where(
        CampaignEvaluation.campaign_id == campaign_id, CampaignEvaluation.status != EvaluationStatus.PENDING)) or 0)
    if row.best_value is None or value < row.best_value:
        row.best_value, row.best_design_id = value, design_id


def job_outcome(s: Session, job_id: int, design_id: int) -> tuple[str | None, dict[str, Any] | None]:
    """(the job's status, the design's metrics of this solver version when it is done)."""
    status = s.scalar(select(Job.status).where(Job.id == job_id))
    if status != JobStatus.DONE:
        return status, None
    return status, s.scalar(select(Result.metrics).where(Result.design_id == design_id,
                                                         Result.solver_version == SOLVER_VERSION))


def outcome_with_gradients(engine: Engine, design_hash: str, parameters: str
                           ) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """(the metrics, the stored gradients with respect to ``parameters``, a gradient key) of the design of this hash
    at this solver version; None for what is not stored."""
    with Session(engine) as s:
        design_id = s.scalar(select(Design.id).where(Design.hash == design_hash))
        if design_id is None:
            return None, None
        metrics = s.scalar(select(Result.metrics).where(Result.design_id == design_id,
                                                        Result.solver_version == SOLVER_VERSION))
        payload = s.scalar(select(Gradient.payload).where(Gradient.design_id == design_id,
                                                          Gradient.solver_version == SOLVER_VERSION,
                                                          Gradient.parameters == parameters))
    return metrics, payload


def catalog_designs(engine: Engine) -> list[tuple[dict[str, Any], dict[str, Any] | None]]:
    """(parameters, metrics) of catalog shells of this solver version, at most CATALOG_SEEDS."""
    with Session(engine) as s:
        rows = s.execute(select(Design.params, Result.metrics).join(Result, Result.design_id == Design.id)
                         .where(Result.solver_version == SOLVER_VERSION).limit(CATALOG_SEEDS)).all()
    return [(row[0], row[1]) for row in rows]


def finish_campaign(engine: Engine, campaign_id: int, owner: str, message: str) -> None:
    """Done, if still running under ``owner``."""
    with write(engine) as s:
        row = s.get(Campaign, campaign_id)
        assert row is not None
        if row.status == CampaignStatus.RUNNING and row.driver_owner == owner:
            row.status = CampaignStatus.DONE
            row.message = message
            row.finished_at = datetime.now(UTC)
            row.driver_owner = None


def release_campaign(engine: Engine, campaign_id: int, owner: str) -> None:
    """Hand a campaign back (its state is saved): the next driver takes it up."""
    with Session(engine) as s, s.begin():
        s.execute(update(Campaign).where(Campaign.id == campaign_id, Campaign.driver_owner == owner)
                  .values(driver_owner=None, driver_expires=None))


def fail_campaign(engine: Engine, campaign_id: int, message: str) -> None:
    with write(engine) as s:
        row = s.get(Campaign, campaign_id)
        if row is not None and row.status == CampaignStatus.RUNNING:
            row.status, row.message = CampaignStatus.FAILED, message[:4000]
            row.finished_at = datetime.now(UTC)


def status_of(engine: Engine, campaign_id: int) -> str | None:
    with Session(engine) as s:
        row = s.get(Campaign, campaign_id)
        return None if row is None else row.status
