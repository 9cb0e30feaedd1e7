"""One settings object for the API, the workers and Alembic (environment or ``.env``)."""

from __future__ import annotations

from functools import lru_cache

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "get_settings"]


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="KNITSHELL_", env_file=".env", extra="ignore")

    database_url: str = Field(default="sqlite:///./data/knitshell.db",
                              description="SQLAlchemy URL: sqlite:///FILE or postgresql+psycopg://...")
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


@lru_cache
def get_settings() -> Settings:
    return Settings()
