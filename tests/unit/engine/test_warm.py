"""The warm-up compiles every kernel: run alone in a fresh interpreter, it leaves
no kernel the engine calls from Python (``*_kernel``; the functions they call are compiled into
them) without a compiled signature, so the first real solve loads them all from the cache."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

SCRIPT = """
import importlib, numba
from core.engine.warm import warm_up
warm_up()
missing = []
found = 0
for name in ("relax", "tangent", "elements.members", "elements.hinges", "elements.contacts", "elements.folds",
             "elements.membranes"):
    module = importlib.import_module("core.engine." + name)
    for attr, value in vars(module).items():
        if isinstance(value, numba.core.registry.CPUDispatcher) and attr.endswith("_kernel"):
            found += 1
            if not value.signatures:
                missing.append(name + "." + attr)
print("FOUND", found)
print("MISSING", " ".join(missing))
"""


@pytest.mark.slow
def test_warm_up_compiles_every_kernel() -> None:
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = {t.split()[0]: t.split()[1:] for t in out.stdout.splitlines() if t.startswith(("FOUND", "MISSING"))}
    assert int(lines["FOUND"][0]) >= 7  # relax, pattern, fill, state, hinge, contact, membrane
    assert lines["MISSING"] == [], f"kernels the warm-up does not compile: {lines['MISSING']}"
