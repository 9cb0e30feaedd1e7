"""The import contracts of pyproject.toml hold, and they are live: a forbidden import breaks them."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run([str(LINT), "--no-cache"], cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


def test_the_layers_hold() -> None:
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout and "8 kept" in out.stdout, out.stdout


def test_an_import_against_the_layers_breaks_them(tmp_path: Path) -> None:
    for package in ("core", "service", "workers"):
        skip = shutil.ignore_patterns("node_modules", "__pycache__")
        shutil.copytree(ROOT / package, tmp_path / package, ignore=skip)
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    network = tmp_path / "core" / "engine" / "network.py"
    network.write_text(network.read_text() + "\nfrom workers import loop  # noqa: E402\n")
    out = _lint(tmp_path)
    assert out.returncode != 0
    verdicts = dict(line.rsplit(" ", 1) for line in out.stdout.splitlines() if line.endswith((" KEPT", " BROKEN")))
    for contract in ("system: cli -> api | workers -> store | export -> core",
                     "core: knit | explore -> shell -> engine",
                     "core is pure: no service, workers, database, HTTP or CLI",
                     "engine in pipeline order"):
        assert verdicts.get(contract) == "BROKEN", (contract, out.stdout)
    assert verdicts["knit export in pipeline order"] == "KEPT"
    assert "core.engine.network -> workers.loop" in out.stdout
