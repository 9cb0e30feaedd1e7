"""Sending a shell's Speckle objects (``core.knit.bridges.speckle_collection``, serialized in an export's
``shell.speckle.json``) with ``specklepy``: to a local transport (a SQLite file Speckle's connectors and
``specklepy.api.operations.receive`` read), or to a Speckle server's project as a new version of a model
(created when it does not exist) when ``speckle_url`` and ``speckle_token`` are set."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Sent", "deserialize", "receive_local", "send_local", "send_to_server"]


@dataclass(frozen=True)
class Sent:
    object_id: str
    where: str
    """The local file, or the version's URL on the server."""


def deserialize(serialized: str) -> Any:
    """The objects of a ``shell.speckle.json``."""
    return _objects(serialized)


def _objects(serialized: str) -> Any:
    from specklepy.api import operations

    with _json_pipeline():
        return operations.deserialize(serialized)


@contextmanager
def _json_pipeline() -> Iterator[None]:
    """specklepy 2026.9 deprecates its JSON object pipeline (send, receive, serialize) for a Parquet bundle that
    only a server ingests; the JSON objects are what a local transport and today's servers take."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        yield


def send_local(serialized: str, folder: Path, name: str = "knitshell") -> Sent:
    """Write the objects to a local SQLite transport in ``folder`` (``name``.db)."""
    from specklepy.api import operations
    from specklepy.transports.sqlite import SQLiteTransport

    folder.mkdir(parents=True, exist_ok=True)
    with _json_pipeline():
        transport = SQLiteTransport(base_path=str(folder), app_name="knitshell", scope=name)
        object_id = operations.send(_objects(serialized), [transport], use_default_cache=False)
    return Sent(object_id, str(folder / f"{name}.db"))


def receive_local(object_id: str, folder: Path, name: str = "knitshell") -> Any:
    """The objects ``send_local`` wrote, read back."""
    from specklepy.api import operations
    from specklepy.transports.sqlite import SQLiteTransport

    with _json_pipeline():
        transport = SQLiteTransport(base_path=str(folder), app_name="knitshell", scope=name)
        return operations.receive(object_id, local_transport=transport)


def send_to_server(serialized: str, url: str, token: str, project_id: str, model_name: str,
                   message: str = "knitshell export") -> Sent:
    """Send the objects to a Speckle server's project and record them as a version of ``model_name``."""
    from urllib.parse import urlparse

    from specklepy.api import operations
    from specklepy.api.client import SpeckleClient
    from specklepy.api.inputs.model_inputs import CreateModelInput
    from specklepy.api.inputs.version_inputs import CreateVersionInput
    from specklepy.transports.server import ServerTransport

    parsed = urlparse(url if "://" in url else f"https://{url}")
    client = SpeckleClient(host=parsed.netloc, use_ssl=parsed.scheme == "https")
    client.authenticate_with_token(token)
    with _json_pipeline():
        transport = ServerTransport(stream_id=project_id, client=client)
        object_id = operations.send(_objects(serialized), [transport], use_default_cache=False)
    models = client.model.get_models(project_id, models_limit=100).items
    model = next((m for m in models if m.name == model_name), None)
    if model is None:
        model = client.model.create(CreateModelInput(name=model_name, description="knitshell shells",
                                                     project_id=project_id))
    version = client.version.create(CreateVersionInput(object_id=object_id, model_id=model.id, project_id=project_id,
                                                       message=message, source_application="knitshell"))
    return Sent(object_id, f"{parsed.scheme}://{parsed.netloc}/projects/{project_id}/models/{model.id}@{version.id}")
