"""Lazy front doors: a subpackage names its public objects without importing their modules
until one is used (PEP 562), so ``import core.shell.design`` does not load the compiled engine."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["front_door"]


def front_door(package: str, homes: dict[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``, whose names live in the modules ``homes`` maps
    them to (module names relative to the package)."""

    def __getattr__(name: str) -> Any:
        if name not in homes:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{homes[name]}"), name)

    def __dir__() -> list[str]:
        return sorted(homes)

    return __getattr__, __dir__
