"""The FastAPI application: a few router inclusions behind the door (:mod:`service.api.guard`)."""

from __future__ import annotations

import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from importlib.metadata import version

import anyio
from fastapi import FastAPI

from service.api import errors
from service.api.deps import Buckets, Downloads
from service.api.guard import Guard
from service.api.routes import apidocs, campaigns, dashboard, exports, hops, jobs, shells
from service.store.db import make_engine, make_sessionmaker
from service.store.settings import Settings, get_settings

__all__ = ["create_app"]

HEALTH_THREADS = 2
"""Threads of /health's own: a crowd holding every thread of the server's pool cannot starve it."""


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        # the routes' thread pool: more threads than this only queue on the GIL (and make every
        # other request, /health included, wait its turn behind them)
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.server_threads
        yield

    # /docs and /redoc are the project's own pages (routes/apidocs.py): FastAPI's load a CDN and inline code
    app = FastAPI(title="knitshell", version=version("knitshell"), lifespan=lifespan, docs_url=None, redoc_url=None,
                  description="Batch design-space exploration of knit membrane tensegrity shells.")
    engine = make_engine(settings.database_url, pool_timeout=settings.pool_timeout_seconds)
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = make_sessionmaker(engine)
    # /health's own connections (and threads, below): requests holding all of the pool cannot starve it
    app.state.health_engine = make_engine(settings.database_url, pool_size=HEALTH_THREADS)
    app.state.health_sessions = make_sessionmaker(app.state.health_engine)
    app.state.export_slots = threading.BoundedSemaphore(settings.max_concurrent_exports)
    app.state.costly = Buckets(settings.costly_per_second, settings.costly_burst)
    app.state.downloads = Downloads(settings.max_concurrent_downloads, settings.max_downloads_per_key)
    app.state.health_threads = anyio.CapacityLimiter(HEALTH_THREADS)

    app.add_middleware(Guard, max_body_bytes=settings.max_body_bytes, exports_need_key=settings.exports_need_key)
    errors.install(app)  # every error a problem details object (RFC 9457)
    app.include_router(jobs.router)
    app.include_router(shells.router)
    app.include_router(exports.router)
    app.include_router(campaigns.router)
    app.include_router(dashboard.router)
    app.include_router(apidocs.router)
    app.include_router(hops.router)  # Grasshopper's Hops components
    return app
