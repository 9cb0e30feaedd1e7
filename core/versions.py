"""The versions a stored result is keyed by, importable without loading the engine.

``SOLVER_VERSION`` is bumped whenever a change can alter the numbers a result holds (the solver or the
scoring): the catalog keys results by it, and a result of another version is recomputed, never
served. ``DESIGN_VERSION`` is bumped whenever a design field is added, removed or changes meaning, so
that a stored design's parameters can be read for what they meant. Their history is in CHANGELOG.md.
"""

from __future__ import annotations

__all__ = ["DESIGN_VERSION", "SOLVER_VERSION"]

SOLVER_VERSION = "2.5.0"
DESIGN_VERSION = "5"
