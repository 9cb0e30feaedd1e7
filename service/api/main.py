"""The FastAPI application: a few router inclusions and a body-size guard."""

from __future__ import annotations

from importlib.metadata import version

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from service.api.routes import campaigns, dashboard, jobs, shells
from service.store.db import make_engine, make_sessionmaker
from service.store.settings import Settings, get_settings

__all__ = ["create_app"]


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()
    app = FastAPI(title="knitshell", version=version("knitshell"),
                  description="Batch design-space exploration of knit membrane tensegrity shells.")
    engine = make_engine(settings.database_url)
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = make_sessionmaker(engine)

    @app.middleware("http")
    async def limit_body(request: Request, call_next):  # type: ignore[no-untyped-def]
        length = request.headers.get("content-length")
        if length is not None and length.isdigit() and int(length) > settings.max_body_bytes:
            return JSONResponse(status_code=413, content={
                "detail": f"request body of {length} bytes exceeds the limit of {settings.max_body_bytes} bytes"})
        return await call_next(request)

    app.include_router(jobs.router)
    app.include_router(shells.router)
    app.include_router(campaigns.router)
    app.include_router(dashboard.router)
    app.mount("/static", StaticFiles(directory=dashboard.PAGE), name="static")
    return app
