"""Sweeps are stored at once and expanded in chunks, on both databases."""

from __future__ import annotations

import threading

from sqlalchemy import create_engine, func, select
from sqlalchemy.orm import Session

from core.shell.presets import preset
from service.store.jobs import SWEEP_CHUNK, expand_sweeps, submit_sweep, sweep_progress
from service.store.models import Design, Job, JobStatus, Sweep

VARY = {"wale_stretch": [1.9, 2.3], "row_spacing": [0.03, 0.12]}  # some points are no valid design


def _submit(engine, n: int) -> int:
    with Session(engine) as s:
        sweep = submit_sweep(s, preset("study-1-10"), VARY, "random", n, 7, 100_000)
        s.commit()
        return sweep.id


def _jobs(engine, sweep_id: int) -> list[tuple[str, str]]:
    with Session(engine) as s:
        return sorted(s.execute(select(Design.hash, Job.status).join(Job, Job.design_id == Design.id)
                                .where(Job.sweep_id == sweep_id)).tuples().all())


def test_a_sweep_is_stored_first_and_expanded_in_chunks_exactly_once(migrated: str) -> None:
    engine = create_engine(migrated)
    n = 3 * SWEEP_CHUNK + 17
    one = _submit(engine, n)
    with Session(engine) as s:
        assert s.scalar(select(func.count()).select_from(Job).where(Job.sweep_id == one)) == 0
        progress = sweep_progress(s, one)
    assert progress is not None and progress["expanded"] == 0 and progress["n"] == n
    assert expand_sweeps(engine, chunks=1) == SWEEP_CHUNK
    with Session(engine) as s:
        assert s.get(Sweep, one).expanded == SWEEP_CHUNK
    assert expand_sweeps(engine) == n - SWEEP_CHUNK
    assert expand_sweeps(engine) == 0
    alone = _jobs(engine, one)
    assert len(alone) == n
    statuses = {status for _, status in alone}
    assert JobStatus.FAILED in statuses and JobStatus.QUEUED in statuses  # invalid points recorded, with why
    # the same request again, expanded by four threads at once: the same points, each once
    two = _submit(engine, n)
    threads = [threading.Thread(target=expand_sweeps, args=(engine,)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert _jobs(engine, two) == alone
    with Session(engine) as s:
        assert s.get(Sweep, two).expanded == n
    engine.dispose()
