"""A catalog to look at: synthetic results (real, valid designs; metrics drawn from a seeded
generator) plus a few shells really evaluated, for the dashboard tests and benchmark."""

from __future__ import annotations

import numpy as np
from sqlalchemy import insert
from sqlalchemy.orm import Session

from core.shell.presets import preset
from core.versions import SOLVER_VERSION
from service.store.db import make_engine
from service.store.models import Design, Job, JobStatus, Result
from service.store.queue import design_hash
from workers.task import run_design


def seed_catalog(url: str, n: int, real: int = 2, seed: int = 0) -> list[int]:
    """n synthetic shells and ``real`` evaluated ones; returns the real ones' result ids."""
    rng = np.random.default_rng(seed)
    engine = make_engine(url)
    base = preset("study-1-10").model_dump(mode="json")
    real_ids = []
    with Session(engine) as s:
        for k in range(real):
            params = {**base, "wale_stretch": 2.0 + 0.05 * k}
            d = Design(hash=design_hash(params), params=params)
            s.add(d)
            s.flush()
            row = run_design(params)
            res = Result(design_id=d.id, **row)
            s.add(res)
            s.add(Job(design_id=d.id, status=JobStatus.DONE, attempts=1, priority=0))
            s.flush()
            real_ids.append(res.id)
        s.commit()
        batch = 5000
        for start in range(0, n, batch):
            m = min(batch, n - start)
            designs = []
            for k in range(start, start + m):
                params = {**base, "upward_bias": round(0.5 + 1e-6 * k, 7)}  # never the base design's 0.03
                designs.append({"hash": design_hash(params), "params": params})
            ids = s.execute(insert(Design).returning(Design.id), designs).scalars().all()
            apex = rng.uniform(0.1, 0.45, m)
            opening = apex * rng.uniform(0.6, 0.95, m)
            foot = rng.uniform(0.35, 0.55, m)
            width = rng.uniform(0.11, 0.13, m)
            crossings = rng.integers(0, 200, m)
            feasible = (opening > 0.2) & (width < 0.125)  # the sketch model's shells pass as "form only"
            s.execute(insert(Result), [
                {"design_id": i, "solver_version": SOLVER_VERSION, "status": "converged", "metrics": {},
                 "apex_height": float(a), "min_opening_height": float(o), "footprint_diameter": float(f),
                 "petal_width": float(w), "pocket_intersections": int(c), "feasible": False,
                 "verdict": "form only" if ok else "infeasible", "fabricable": True,
                 "converged": True, "stable": True}
                for i, a, o, f, w, c, ok in zip(ids, apex, opening, foot, width, crossings, feasible, strict=True)])
            s.commit()
    engine.dispose()
    return real_ids
