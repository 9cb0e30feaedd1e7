"""A short soak: 8 clients of mixed reads and writes with 2 worker processes, on SQLite
and PostgreSQL, then the abuse figures; ``python -m benchmarks.soak`` runs it for longer."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.soak import export_memory, soak


@pytest.mark.serial  # latency bounds: run alone, after the parallel part (Makefile)
def test_a_soak_of_mixed_traffic_makes_no_server_error_and_loses_nothing(database_url: str, tmp_path: Path) -> None:
    r = soak(database_url, seconds=15, clients=8, workers=2, log=tmp_path / "soak.log")
    assert r["requests"] > 100 and r["server_errors"] == 0 and r["resets"] == 0, r
    assert r["sweeps_accepted"] > 0 and r["sweeps_unfinished"] == 0 and r["jobs_left"] == 0, r
    assert r["results_duplicated"] == 0, r
    assert r["anonymous_exports"] == {401: 40} and r["health_ms_p50"] < 100 and r["health_ms_max"] < 1000, r
    assert set(r["keyed_exports"]) <= {200, 202} and sum(r["keyed_exports"].values()) == 40, r
    assert r["anonymous_rss_growth_mb"] < 100 and r["keyed_rss_growth_mb"] < 100, r
    assert r["chunked_200mb_status"] in (413, -1) and r["chunked_bytes_sent_mb"] < 50, r


def test_a_csv_export_streams_in_bounded_memory(sqlite_url: str, tmp_path: Path) -> None:
    """30,000 shells exported as CSV through the real server: every row arrives and the server's
    resident memory grows by less than the issue's 200 MB (measured: about 100 MB whatever the size,
    5,000 to 90,000 rows: the first export's fixed cost; the whole table used to be loaded)."""
    r = export_memory(sqlite_url, 30_000, tmp_path / "export.log")
    assert r["csv_lines"] == 30_001 and r["growth_mb"] < 200, r
