"""One settings object for the API, the workers and Alembic (environment or ``.env``)."""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "default_data_dir", "get_settings"]


def default_data_dir() -> Path:
    """Where the catalog lives unless told: ``$XDG_DATA_HOME/knitshell`` (``~/.local/share/knitshell``), the
    same folder whatever the current directory (``make run`` sets ``KNITSHELL_DATA_DIR`` to the checkout's
    ``data/``)."""
    base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
    return Path(base) / "knitshell"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="KNITSHELL_", env_file=".env", extra="ignore")

    data_dir: Path = Field(default_factory=default_data_dir,
                           description="the folder of the embedded catalog (knitshell.db) and of the local API key "
                                       "`knitshell run` keeps; resolved to an absolute path once")
    database_url: str = Field(default="",
                              description="SQLAlchemy URL: sqlite:///FILE or postgresql+psycopg://...; unset: "
                                          "sqlite:///DATA_DIR/knitshell.db. A relative SQLite file is resolved "
                                          "against the current directory once, here")
    lease_seconds: float = Field(default=60.0, gt=0, description="a claimed job's lease, s")
    heartbeat_seconds: float = Field(default=2.0, gt=0, description="lease renewal and liveness period, s")
    dead_after_seconds: float = Field(
        default=8.0, gt=0,
        description="a worker or driver not seen for this long is dead: its jobs and campaign are claimable "
                    "at once instead of at the end of their lease, s")
    poll_seconds: float = Field(default=0.5, gt=0, description="idle worker's wait between claims, s")
    claim_batch: int = Field(default=4, ge=1, le=1000, description="jobs a worker claims at first")
    max_claim_batch: int = Field(
        default=100, ge=1, le=1000,
        description="jobs a worker claims at most: it sizes each claim to about claim_seconds of work from its own "
                    "mean job time (cheap jobs in batches of up to this many; set it to claim_batch for fixed batches)")
    claim_seconds: float = Field(default=1.0, gt=0, description="work a claimed batch should hold, s")
    max_attempts: int = Field(default=3, ge=1, le=20, description="tries before a job is failed")
    job_timeout_seconds: float | None = Field(
        default=300.0, gt=0, description="a job running longer fails with the reason (a hard bound, unlike the "
                                         "solver's max_seconds); unset: no limit")
    store_every_seconds: float = Field(
        default=0.2, ge=0, description="results a worker computes within this long are stored together, in one "
                                      "transaction (cheap jobs: one per claimed batch); a longer job is stored at once")
    evaluator: str = Field(default="workers.task:run_design",
                           description="module:function a worker evaluates each design with (benchmarks.store "
                                       "puts a stand-in of fixed cost here)")
    warm_up: bool = Field(default=True, description="a worker compiles the engine's kernels (a tiny solve) before "
                          "its first claim, so a cold compiled cache (a new host: about 25 s) does not stall a "
                          "claimed batch; under 1 s when the cache is warm")
    worker_nice: int = Field(default=5, ge=0, le=19,
                             description="steps below the process that starts them the workers and campaign drivers "
                                         "run at (os.nice): on a host they share with the API its requests go first, "
                                         "and a key's flood of work cannot slow the others' requests much "
                                         "(benchmarks.soak); 0 runs them at the API's priority. The knitout check's "
                                         "interpreter processes run 10 below their worker")
    worker_memory_mb: int | None = Field(default=None, ge=256, description="address-space cap of each worker "
                                                                          "process, MB; a job needing more fails")
    max_sweep_points: int = Field(default=10_000, ge=1, description="points one sweep request may queue")
    max_waiting_per_key: int = Field(default=20_000, ge=1, description="designs one API key may have waiting "
                                                                       "(queued, running, not yet expanded)")
    max_campaign_budget: int = Field(default=2000, ge=1, description="evaluations one campaign may ask for")
    server_threads: int = Field(
        default=40, ge=1, le=200,
        description="threads of one API server process for its routes (a request waiting for SQLite's write "
                    "lock holds one: with 8, reads queued behind waiting writes, read p50 60 -> 236 ms in the "
                    "soak); /health has two of its own")
    pool_timeout_seconds: float = Field(
        default=10.0, gt=0, le=300,
        description="a request waiting longer than this for one of the API server's database connections is "
                    "answered 503 with Retry-After, s")
    min_free_disk_mb: float = Field(default=200.0, ge=0,
                                    description="/health warns when the embedded catalog's disk has less free, MB")
    max_body_bytes: int = Field(default=1_000_000, ge=1024, description="largest request body, bytes")
    reads_need_key: bool = Field(default=False, description="close reads to holders of an API key")
    exports_need_key: bool = Field(default=True, description="knit exports and bulk catalog downloads (the "
                                                             "expensive reads) need an API key")
    max_concurrent_exports: int = Field(
        default=2, ge=1, le=64,
        description="knit exports computed at once: queued exports run on workers, at most this many at a time "
                    "across the service; the dashboard's one-section stitch map and Parquet downloads, computed "
                    "in the server, take one of as many slots per server process or get a 503")
    export_timeout_seconds: float = Field(default=3600.0, gt=0, description="a queued export running longer "
                                                                            "fails with the reason, s")
    export_abandon_seconds: float = Field(
        default=120.0, gt=0,
        description="a running export that no client has asked about (request, status poll) for this long is "
                    "cancelled, its knitout check stopped, s")
    max_export_bytes: int = Field(default=256 * 2**20, ge=2**20, description="largest export file cached, bytes")
    export_cache_bytes: int = Field(
        default=2 * 2**30, ge=2**20,
        description="bytes of export files the cache keeps: past it the least recently used files are deleted "
                    "(and computed again when asked for)")
    hops_wait_seconds: float = Field(
        default=20.0, ge=0, le=300,
        description="how long a Grasshopper Hops evaluation waits for the workers before it answers 'queued' (the "
                    "component is recomputed to fetch the shell), s; a design the catalog holds answers at once")
    speckle_url: str | None = Field(default=None, description="a Speckle server (https://app.speckle.systems or "
                                                              "your own): `knitshell export --format speckle "
                                                              "--send` sends the shell there")
    speckle_token: str | None = Field(default=None, description="a personal access token of that Speckle server "
                                                                "(scopes streams:write, profile:read)")
    max_exports_per_key: int = Field(default=4, ge=1, le=1000,
                                     description="exports one API key may have queued or running (429 past it)")
    export_share: float = Field(
        default=0.5, gt=0, le=1,
        description="while design jobs wait, exports run on at most this share of the live workers (at least "
                    "one): exports cannot starve the design work, and take every worker when it is idle")
    max_concurrent_downloads: int = Field(
        default=16, ge=1, le=1000,
        description="export files and CSV catalogs one API server process streams at once (503 with "
                    "Retry-After past it); each holds one 256 KiB piece in memory")
    costly_per_second: float = Field(
        default=5.0, gt=0, description="costly requests (knit exports, downloads, CSV and Parquet catalogs) one key, "
                                       "or one address without a key, may make a second on average (429 past it)")
    costly_burst: int = Field(default=30, ge=1, description="of those, how many may come at once")
    max_downloads_per_key: int = Field(default=4, ge=1, le=1000,
                                       description="of those, streams one API key may hold at once (429 past it)")


    @model_validator(mode="after")
    def _resolved(self) -> Settings:
        """The data folder and a SQLite file as absolute paths: every later use (a worker, a subprocess, another
        folder) names the same catalog."""
        self.data_dir = self.data_dir.expanduser().resolve()
        if not self.database_url:
            self.database_url = f"sqlite:///{self.data_dir / 'knitshell.db'}"
        elif self.database_url.startswith("sqlite:///") and not self.database_url.startswith("sqlite:////"):
            rest = self.database_url.removeprefix("sqlite:///")
            if rest and not rest.startswith(":memory:") and not rest.startswith("file:"):
                self.database_url = f"sqlite:///{Path(rest).expanduser().resolve()}"
        return self

    @property
    def sqlite_path(self) -> Path | None:
        """The embedded catalog's file, when the catalog is one."""
        if not self.database_url.startswith("sqlite:///"):
            return None
        rest = self.database_url.removeprefix("sqlite:///").split("?", 1)[0]
        return None if not rest or rest.startswith(":memory:") else Path(rest)


@lru_cache
def get_settings() -> Settings:
    return Settings()
