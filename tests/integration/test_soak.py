"""A short soak: 8 clients of mixed reads and writes with 2 worker processes, on SQLite
and PostgreSQL, then the abuse figures; ``python -m benchmarks.soak`` runs it for longer."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.soak import download_memory, export_memory, soak


@pytest.mark.serial  # latency bounds: run alone, after the parallel part (Makefile)
def test_a_soak_of_mixed_traffic_makes_no_server_error_and_loses_nothing(database_url: str, tmp_path: Path) -> None:
    r = soak(database_url, seconds=15, clients=8, workers=2, log=tmp_path / "soak.log")
    assert r["requests"] > 100 and r["server_errors"] == 0 and r["resets"] == 0, r
    assert r["sweeps_accepted"] > 0 and r["sweeps_unfinished"] == 0 and r["jobs_left"] == 0, r
    assert r["results_duplicated"] == 0, r
    assert r["anonymous_exports"] == {401: 40} and r["health_ms_p50"] < 100 and r["health_ms_max"] < 1000, r
    keyed = r["keyed_exports"]  # one key's burst of costly requests (30) answered, the rest told to wait
    assert set(keyed) <= {200, 202, 429} and sum(keyed.values()) == 40, r
    assert keyed.get(200, 0) + keyed.get(202, 0) >= 30 and keyed.get(429, 0) <= 10, r
    assert r["anonymous_rss_growth_mb"] < 100 and r["keyed_rss_growth_mb"] < 100, r
    assert r["chunked_200mb_status"] in (413, -1) and r["chunked_bytes_sent_mb"] < 50, r


@pytest.mark.serial  # latency bounds, a CPU hog
def test_a_hostile_tenant_starves_no_one_and_bounds_hold(database_url: str, tmp_path: Path) -> None:
    """Beside 6 well-behaved clients, a read key floods knit exports of every format with the check forced
    and holds 20 slow CSV downloads, and a write key floods sweeps of 5,000 designs and campaigns of 2,000:
    no server error; the flood meets 429s (exports in flight, downloads a key, costly requests a second,
    the quota); the well-behaved sweeps all finish and their designs keep being computed; memory and the
    database stay bounded. (The latency beside a run without the hostile tenant: ``python -m
    benchmarks.soak``.)"""
    r = soak(database_url, seconds=20, clients=6, workers=2, log=tmp_path / "soak.log", hostile=True, downloads=20)
    assert r["server_errors"] == 0 and r["hostile_server_errors"] == 0 and r["resets"] == 0, r
    codes = r["hostile_codes"]
    assert codes.get("429", 0) > 0 and set(codes) <= {"200", "202", "429", "503"}, codes
    assert r["sweeps_accepted"] > 0 and r["sweeps_unfinished"] == 0 and r["jobs_left"] == 0, r
    # not starved: the well-behaved key's designs were computed while the flood ran, which goes on until the first
    # is done, up to soak.FLOOD_CAP (how fast is the benchmark's figure, python -m benchmarks.soak: a rate bound
    # here would measure the shared machine's load; measured, on a machine 4x slower than usual no design was done
    # in the 20 s window, by this commit or the one before it)
    assert r["designs_per_s"] > 0, r
    # reads stay answered at human speed beside the flood; the bound is loose because it times a shared machine
    # (measured: 300-560 ms on one 4x slower than usual, where 500 ms failed once; the benchmark has the ratio)
    assert r["read_p50_ms"] < 1500, r
    assert r["server_rss_peak_mb"] - r["server_rss_before_mb"] < 300 and r["database_growth_mb"] < 300, r


def test_a_csv_export_streams_in_bounded_memory(sqlite_url: str, tmp_path: Path) -> None:
    """30,000 shells exported as CSV through the real server: every row arrives and the server's
    resident memory grows by less than the issue's 200 MB (measured: about 100 MB whatever the size,
    5,000 to 90,000 rows: the first export's fixed cost; the whole table used to be loaded)."""
    r = export_memory(sqlite_url, 30_000, tmp_path / "export.log")
    assert r["csv_lines"] == 30_001 and r["growth_mb"] < 200, r


def test_slow_downloads_of_a_large_export_stream_in_bounded_memory(database_url: str, tmp_path: Path) -> None:
    """40 slow downloads at once of a 19 MB export (the finding: 80 raised the server to 1.96 GB, 1.5 GB held
    after): 16 stream (the cap), each a piece at a time, the rest are 503s; the server grows by tens of MB."""
    r = download_memory(database_url, 19, 40, tmp_path / "download.log")
    assert set(r["codes"]) <= {200, 503} and r["codes"].get(200, 0) >= 16, r
    assert r["complete"] == r["codes"][200], r  # every streamed download got the whole file
    assert r["rss_peak_mb"] - r["rss_before_mb"] < 150 and r["rss_after_mb"] - r["rss_before_mb"] < 100, r
