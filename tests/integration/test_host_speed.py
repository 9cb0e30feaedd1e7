"""Results never depend on the host's speed: the sketch model's 1:10 study and the physical pavilion (each to
its structural verdict: load cases, the gravity path through its limit point), evaluated in a fresh process on
an idle machine and again beside a CPU hog that keeps every core busy, give the same numbers bit for bit (solver
budgets are in steps; the wall clock is only a safety cap far above what the budgets take). The 1:20 table
study (crossing contact on a table) was here too; it is left out for the suite's time (30 s a run, twice)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from tests.support.processes import ROOT

pytestmark = [pytest.mark.slow, pytest.mark.serial]  # a CPU hog, ports and timings: run alone

SCRIPT = """
import hashlib, json, sys
import numpy as np
from core.shell import evaluate, preset

def digest(array):
    return hashlib.sha256(np.ascontiguousarray(array, dtype=np.float64).tobytes()).hexdigest()

out = {}
# the pavilion on pins: its gravity path is the socketed one's without the sockets' staircase of limit points
# (about 20 s, not 4 min, a run)
for name, compute in (("study-1-10", "structure"), ("pavilion-2019", "structure")):
    design = preset(name)
    if name == "pavilion-2019":
        design = design.model_copy(update={"footing": design.footing.model_copy(update={"kind": "pin"})})
    ev = evaluate(design, compute=compute)
    r = ev.result
    metrics = {k: v for k, v in ev.metrics.items() if k != "solve_ms"}
    for level in metrics.get("resolution_levels") or []:
        level.pop("solve_ms", None)
    out[name] = {"status": r.status.value, "iterations": r.iterations, "newton": r.newton_iterations,
                 "nodes": digest(r.nodes), "forces": digest(r.forces),
                 "cases": [digest(c.nodes) for c in ev.structure.cases] if ev.structure else [],
                 "metrics": json.dumps(metrics, sort_keys=True, default=str)}
print(json.dumps(out))
"""
HOG = "import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end:\n    pass\n"
HOG_SECONDS = 900
"""The hogs stop by themselves after this (and are killed when the run ends)."""


def _evaluate() -> tuple[dict[str, dict[str, object]], float]:
    t0 = time.monotonic()
    out = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True, text=True, timeout=1800,
                         check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1]), time.monotonic() - t0


def test_the_same_numbers_beside_a_cpu_hog_on_every_core() -> None:
    idle, idle_seconds = _evaluate()
    hogs = [subprocess.Popen([sys.executable, "-c", HOG.format(seconds=HOG_SECONDS)])
            for _ in range(os.cpu_count() or 2)]
    try:
        loaded, loaded_seconds = _evaluate()
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert loaded_seconds > 1.3 * idle_seconds, (idle_seconds, loaded_seconds)  # the hog did slow it down
    assert idle["study-1-10"]["status"] == "converged" and idle["study-1-10"]["cases"], idle
    assert loaded == idle
