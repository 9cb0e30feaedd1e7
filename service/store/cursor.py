"""Keyset-paging cursors: the last row's sort value and id, opaque to the client."""

from __future__ import annotations

import base64
import json
from typing import Any

from service.store.requests import CatalogError

__all__ = ["decode", "encode"]


def encode(values: list[Any]) -> str:
    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode()


def decode(cursor: str) -> list[Any]:
    try:
        values = json.loads(base64.urlsafe_b64decode(cursor.encode()))
        assert isinstance(values, list) and len(values) == 2
        return values
    except Exception:  # noqa: BLE001
        raise CatalogError([("cursor", "not a cursor this API returned")]) from None
