"""Concurrent writers on the embedded SQLite catalog, against a real server.

Every write request reads the API key first. In a deferred transaction its first INSERT must
then upgrade to the write lock, and SQLite answers SQLITE_BUSY at once if another connection has
committed meanwhile; the busy timeout never applies. Write requests now take the write lock when
they begin (BEGIN IMMEDIATE), so concurrent writers queue behind the busy timeout instead of
failing.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from service.store.migrate import upgrade
from tests.integration.test_end_to_end import _key
from tests.support.processes import env_for, start_api, stop

pytestmark = pytest.mark.serial  # timing bounds or a CPU hog: run alone, after the parallel part (Makefile)


def test_concurrent_posts_on_sqlite_all_land(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'catalog.db'}"
    upgrade(url)
    key = _key(url)
    api, base = start_api(env_for(url), tmp_path / "api.log")
    try:
        def post(k: int) -> int:
            with httpx.Client(base_url=base, headers={"X-API-Key": key}, timeout=60) as client:
                codes = []
                for j in range(10):
                    body = {"preset": "study-1-10", "overrides": {"wale_stretch": 1.9 + 0.001 * (10 * k + j)}}
                    codes.append(client.post("/api/v1/jobs", json=body).status_code)
                return sum(c == 202 for c in codes)

        with ThreadPoolExecutor(8) as pool:
            landed = list(pool.map(post, range(8)))
        assert landed == [10] * 8, landed
        assert httpx.get(base + "/health", timeout=10).json()["queue_depth"] == 80
    finally:
        stop(api)


def test_concurrent_sweeps_of_one_key_cannot_all_pass_its_quota(database_url: str, tmp_path: Path) -> None:
    """Ten sweeps of 100 at once from one key with a quota of 250 waiting: at most two are accepted, the rest are
    429s, and the key never has more than its quota waiting (the key's row is locked while the quota is counted;
    without the lock, on PostgreSQL all ten passed)."""
    from sqlalchemy import create_engine
    from sqlalchemy.orm import Session

    from service.store.jobs import waiting
    from service.store.models import ApiKey

    upgrade(database_url)
    key = _key(database_url)
    api, base = start_api(env_for(database_url, KNITSHELL_MAX_WAITING_PER_KEY="250"), tmp_path / "api.log")
    body = {"preset": "study-1-10", "vary": {"wale_stretch": [1.9, 2.3]}, "method": "sobol", "n": 100}
    try:
        def post(_: int) -> int:
            with httpx.Client(base_url=base, headers={"X-API-Key": key}, timeout=60) as client:
                return client.post("/api/v1/sweeps", json=body).status_code

        with ThreadPoolExecutor(10) as pool:
            codes = list(pool.map(post, range(10)))
    finally:
        stop(api)
    assert sorted(set(codes)) == [202, 429] and codes.count(202) == 2, codes
    engine = create_engine(database_url)
    with Session(engine) as s:
        key_id = s.query(ApiKey.id).one()[0]
        assert waiting(s, key_id) <= 250
    engine.dispose()
