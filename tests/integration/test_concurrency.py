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
