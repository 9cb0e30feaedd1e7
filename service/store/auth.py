"""API keys: shown once at creation, stored as SHA-256 hashes."""

from __future__ import annotations

import hashlib
import secrets

from sqlalchemy import select
from sqlalchemy.orm import Session

from service.store.models import ApiKey

__all__ = ["create_key", "check_key"]


def _hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def create_key(session: Session, name: str) -> str:
    token = "ks_" + secrets.token_urlsafe(24)
    session.add(ApiKey(name=name, hash=_hash(token)))
    session.flush()
    return token


def check_key(session: Session, token: str | None) -> bool:
    if not token:
        return False
    return session.scalar(select(ApiKey.id).where(ApiKey.hash == _hash(token))) is not None
