"""Results stored in bulk: one transaction for a claimed batch of cheap jobs, on both
databases; a job whose lease another worker took is left to it."""

from __future__ import annotations

from sqlalchemy import create_engine, func, select, update
from sqlalchemy.orm import Session

from service.store.models import Job, Result
from service.store.queue import claim, complete_many, enqueue
from service.store.settings import Settings
from workers.loop import claim_size


def _row(apex: float) -> dict:
    return {"solver_version": "test", "status": "converged", "metrics": {"apex_height": apex}, "form": None,
            "apex_height": apex}


def test_a_batch_is_stored_in_one_call_and_a_lost_lease_is_skipped(migrated: str) -> None:
    engine = create_engine(migrated)
    with Session(engine) as s:
        for k in range(6):
            enqueue(s, {"n_petals": 3, "wale_stretch": 1.9 + 0.01 * k})
        s.commit()
    batch = claim(engine, "w1", 6, 60.0)
    assert len(batch) == 6
    lost = batch[0][0]
    with engine.begin() as conn:  # another worker took this one over
        conn.execute(update(Job).where(Job.id == lost).values(lease_owner="w2"))
    stored = complete_many(engine, "w1", [(j, d, _row(1.0 + k)) for k, (j, d) in enumerate(batch)])
    assert sorted(stored) == sorted(j for j, _ in batch[1:])
    with Session(engine) as s:
        assert s.scalar(select(func.count()).select_from(Result)) == 5
        assert s.scalar(select(Job.status).where(Job.id == lost)) == "running"
        done = s.scalar(select(func.count()).select_from(Job).where(Job.status == "done"))
        assert done == 5
    engine.dispose()


def test_claims_are_sized_to_the_job_time() -> None:
    s = Settings(claim_batch=4, max_claim_batch=100, claim_seconds=1.0)
    assert claim_size(s, None) == 4  # no job timed yet
    assert claim_size(s, 0.001) == 100  # 1 ms jobs: capped
    assert claim_size(s, 0.05) == 20  # about a second of work
    assert claim_size(s, 5.0) == 4  # slow jobs: never below the first claim
    assert claim_size(Settings(claim_batch=2, max_claim_batch=2), 0.001) == 2  # fixed batches


def test_a_design_that_kills_its_worker_fails_after_max_attempts_and_its_batch_mates_are_not_charged(
        migrated: str) -> None:
    """A worker dies (its lease runs out) while computing the third job of its batch of five, the first two
    stored: three times. The dead batches' first unfinished job is charged each death and fails after
    max_attempts with the reason; the jobs after it, which never started, are given their attempts back and
    stay queued; the stored ones are not touched. (Before: every stale job was reclaimed whatever its attempts,
    so the design crash-looped every worker forever, and each death charged the whole batch.)"""
    import time

    from service.store.queue import DIED

    engine = create_engine(migrated)
    with Session(engine) as s:
        for k in range(5):
            enqueue(s, {"n_petals": 3, "wale_stretch": 1.9 + 0.01 * k})
        s.commit()
    ids = None
    for death in range(1, 4):
        batch = claim(engine, f"dying-{death}", 5, 0.05, max_attempts=3)
        if ids is None:
            ids = [j for j, _ in batch]
            assert ids == sorted(ids) and len(ids) == 5
            assert complete_many(engine, "dying-1", [(j, d, _row(1.0)) for j, d in batch[:2]]) == ids[:2]
        else:
            assert [j for j, _ in batch] == ids[2:]  # the unfinished ones come back, in order
        time.sleep(0.1)  # the lease runs out: this worker is dead
    with Session(engine) as s:  # the next claim (any worker's) sorts out the last death
        assert claim(engine, "alive", 0, 60.0, max_attempts=3) == []
        jobs = {j.id: j for j in s.scalars(select(Job))}
    assert [jobs[i].status for i in ids] == ["done", "done", "failed", "queued", "queued"]
    assert jobs[ids[2]].attempts == 3 and jobs[ids[2]].error == DIED and jobs[ids[2]].lease_owner is None
    assert [jobs[i].attempts for i in ids[3:]] == [0, 0]  # never started: never charged
    later = claim(engine, "alive", 5, 60.0, max_attempts=3)
    assert [j for j, _ in later] == ids[3:]  # the rest still get computed
    engine.dispose()
