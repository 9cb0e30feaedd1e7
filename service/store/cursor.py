"""Keyset-paging cursors: the last row's sort value and id, opaque to the client."""

from __future__ import annotations

import base64
import json
import math
from typing import Any

from service.store.requests import CatalogError

__all__ = ["decode", "encode"]


def encode(values: list[Any]) -> str:
    return base64.urlsafe_b64encode(json.dumps(values).encode()).decode()


MAX_ID = 2**31 - 1
"""Row ids are INTEGER columns."""


def _fits(value: Any, kind: type) -> bool:
    """A sort value of the column's type (bool, int, float or str); JSON ints pass for floats."""
    if kind is bool:
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    if kind is int:
        return isinstance(value, int) and abs(value) <= 2**63 - 1
    if kind is float:
        return isinstance(value, int | float) and math.isfinite(value) and abs(value) <= 1e300
    return isinstance(value, str) and len(value) <= 1000 and "\x00" not in value  # PostgreSQL text holds no NUL


def decode(cursor: str, kind: type = int) -> list[Any]:
    """The (sort value, id) of a cursor this API returned; a CatalogError for anything else,
    including values of another type than the sort column's ``kind`` (the database would refuse them)."""
    try:
        if len(cursor) > 4096:
            raise ValueError
        values = json.loads(base64.urlsafe_b64decode(cursor.encode()))
        if not (isinstance(values, list) and len(values) == 2):
            raise ValueError
        value, last_id = values
        if not (_fits(last_id, int) and 1 <= last_id <= MAX_ID and _fits(value, kind)):
            raise ValueError
        return values
    except Exception:  # noqa: BLE001 - whatever it is, it is not one of ours
        raise CatalogError([("cursor", "not a cursor this API returned")]) from None
