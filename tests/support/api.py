"""An in-process API client with a key of its own, on a migrated database."""

from __future__ import annotations

from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from service.api.main import create_app
from service.store.auth import create_key
from service.store.settings import Settings


def keyed_client(url: str, **settings: object) -> TestClient:
    """A TestClient (not entered) of the app on ``url`` with ``settings``, its X-API-Key header set."""
    app = create_app(Settings(database_url=url, **settings))  # type: ignore[arg-type]
    with Session(app.state.engine) as s:
        key = create_key(s, "t")
        s.commit()
    client = TestClient(app)
    client.headers["X-API-Key"] = key
    return client
