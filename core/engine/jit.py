"""The engine's compiled kernels: numba's ``njit`` with an on-disk cache keyed by the engine's source.

Numba checks a cached kernel against its own file only (modification time and size). The engine's
kernels inline helpers from other files (each element's forces into the relaxation's loop, the law
lookup and the finite-difference Hessian into the elements' kernels), so an edit to a helper would
leave the kernels that inline it running the old machine code, with no error.

So every kernel's cache lives in a directory named after a hash of all the engine's sources
(``<root>/engine-<hash>``): any edit under ``core/engine`` starts an empty cache, and a checkout
never loads code compiled from other sources. ``<root>`` is ``NUMBA_CACHE_DIR`` when it is set
(a worker image, the cold-start benchmark), else ``core/engine/__pycache__/numba``; the other
versions' directories under the default root are removed as they go stale.

Import :data:`njit` from here (``@njit(nogil=True)``): it is ``numba.njit(cache=True, ...)`` with
the cache directory set before the first kernel is decorated.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
from pathlib import Path

import numba as nb

__all__ = ["CACHE_DIR", "SOURCE_HASH", "cache_dir", "njit", "source_hash"]

ENGINE = Path(__file__).resolve().parent


def source_hash(folder: Path = ENGINE) -> str:
    """The first 16 hex digits of the SHA-256 of every ``*.py`` file under ``folder`` (relative paths and
    bytes, in path order)."""
    digest = hashlib.sha256()
    for path in sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts):
        digest.update(path.relative_to(folder).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()[:16]


def cache_dir(digest: str, user: str | None = None, default: Path = ENGINE / "__pycache__" / "numba") -> Path:
    """``<root>/engine-<digest>``: ``root`` is ``user`` (``NUMBA_CACHE_DIR``) if given, else ``default``,
    where the directories of other digests are removed."""
    if user:
        return Path(user) / f"engine-{digest}"
    root = default
    if root.is_dir():
        for old in root.glob("engine-*"):
            if old.name != f"engine-{digest}":
                shutil.rmtree(old, ignore_errors=True)
    return root / f"engine-{digest}"


SOURCE_HASH = source_hash()
CACHE_DIR = cache_dir(SOURCE_HASH, os.environ.get("NUMBA_CACHE_DIR"))
nb.config.CACHE_DIR = str(CACHE_DIR)  # type: ignore[attr-defined]  # read when a kernel is decorated

njit = functools.partial(nb.njit, cache=True)
"""``numba.njit`` with the on-disk cache on, in :data:`CACHE_DIR`."""
