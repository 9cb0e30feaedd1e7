"""The knitshell command line, run as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.support.check import imbalance

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "prism.json"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "service.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=300)


def test_help_lists_commands() -> None:
    out = run("--help")
    assert out.returncode == 0
    assert "formfind" in out.stdout


def test_formfind_json_result(tmp_path: Path) -> None:
    target = tmp_path / "result.json"
    out = run("formfind", str(EXAMPLE), "--json", "--out", str(target))
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result == json.loads(target.read_text())
    for key in ("status", "message", "iterations", "residual_abs", "residual_rel", "solve_ms",
                "stable", "min_stiffness_eigenvalue", "nodes", "members"):
        assert key in result
    assert result["status"] == "converged"
    spec = json.loads(EXAMPLE.read_text())["network"]
    members = spec["members"]
    fixed = np.zeros((6, 3), bool)
    for s in spec["supports"]:
        fixed[s["node"]] = s["fix"]
    loads = np.zeros((6, 3))
    for ld in spec["loads"]:
        loads[ld["node"]] = ld["force"]
    worst, tmax = imbalance(np.array(result["nodes"]), [(m["i"], m["j"]) for m in members],
                            [m["kind"] == "cable" for m in members],
                            [m["rest_length"] for m in members], [m["ea"] for m in members],
                            fixed, loads)
    assert worst <= 1e-9 * tmax + 1e-6
    assert len(result["members"]) == len(members)


def test_formfind_summary_is_readable() -> None:
    out = run("formfind", str(EXAMPLE))
    assert out.returncode == 0
    assert "converged" in out.stdout and "residual_rel" in out.stdout


def _write(tmp_path: Path, mutate) -> Path:
    data = json.loads(EXAMPLE.read_text())
    mutate(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    return path


def test_bad_inputs_exit_nonzero_naming_the_field(tmp_path: Path) -> None:
    cases = {
        "network.members[2].j": lambda d: d["network"]["members"][2].update(j=99),
        "network.members.0.rest_length": lambda d: d["network"]["members"][0].update(rest_length=-1),
        "network.members[1]": lambda d: d["network"]["members"][1].update(j=1, i=1),
        "network.nodes.3.0": lambda d: d["network"]["nodes"].__setitem__(3, [float("nan"), 0, 0]),
        # hostile numbers: an input error naming the field and its limit, not a traceback
        "network.nodes.1.2: Input should be less than or equal to 1000000":
            lambda d: d["network"]["nodes"].__setitem__(1, [0, 0, 1e308]),
        "network.members.0.i: Input should be less than or equal to 2147483647":
            lambda d: d["network"]["members"][0].update(i=2**64),
        "network.loads.0.force.2": lambda d: d["network"].update(loads=[{"node": 0, "force": [0, 0, -1e300]}]),
        "network.colour": lambda d: d["network"].update(colour="red"),
        "solver.tolerance": lambda d: d["solver"].update(tolerance=2.0),
    }
    for field, mutate in cases.items():
        out = run("formfind", str(_write(tmp_path, mutate)))
        assert out.returncode == 2, (field, out.stdout)
        assert field in out.stderr, (field, out.stderr)


def test_unreadable_file_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "broken.json"
    path.write_text("{not json")
    out = run("formfind", str(path))
    assert out.returncode == 2 and "not valid JSON" in out.stderr
    out = run("formfind", str(tmp_path / "missing.json"))
    assert out.returncode == 2 and "cannot read" in out.stderr
    path.write_text('{"network": ' + "[" * 100_000 + "]" * 100_000 + "}")
    out = run("formfind", str(path))
    assert out.returncode == 2 and "nested too deeply" in out.stderr and "Traceback" not in out.stderr
    path.write_text('{"rows": ' + "9" * 5001 + "}")  # past Python's 4,300-digit integer conversion
    out = run("formfind", str(path))
    assert out.returncode == 2 and "too long" in out.stderr and "5001 digits" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_mechanism_is_a_result_not_a_crash(tmp_path: Path) -> None:
    path = _write(tmp_path, lambda d: d["network"].update(supports=[]))
    out = run("formfind", str(path), "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "mechanism"


def test_preset_and_schema() -> None:
    out = run("preset", "pavilion-2019-linear")
    assert out.returncode == 0
    design = json.loads(out.stdout)
    assert design["n_petals"] == 3 and design["wale_strut_lengths"] == [1.51, 1.71]
    out = run("params", "--schema")
    schema = json.loads(out.stdout)
    assert "wale_stretch" in schema["properties"] and schema["properties"]["n_petals"]["maximum"] == 8
    out = run("params")  # the table: every field, its bounds from the schema's own limits
    assert out.returncode == 0, out.stderr
    assert "ge 2 le 8" in out.stdout and "membrane_model" in out.stdout and "StrutSection" in out.stdout
    out = run("preset", "nope")
    assert out.returncode == 2 and "pavilion-2019-linear" in out.stderr


def test_formfind_a_design(tmp_path: Path) -> None:
    form = tmp_path / "form.json"
    out = run("formfind", "--preset", "study-1-10", "--compute", "form", "--json", "--out", str(form))
    assert out.returncode == 0, out.stderr
    payload = json.loads(out.stdout)
    # the sketch model's shape and knitting pass; it makes no structural verdict, so never "feasible"
    assert payload["verdict"] == "form only" and payload["feasible"] is False and not payload["reasons"]
    assert payload["metrics"]["n_struts"] == 90
    # the default runs the structure stage: the linear model's abstract stiffnesses give it no verdict either
    out = run("formfind", "--preset", "study-1-10", "--json")
    assert out.returncode == 0, out.stderr
    payload = json.loads(out.stdout)
    assert payload["metrics"]["stage"] == "structure" and payload["metrics"]["structurally_sound"] is None
    assert payload["verdict"] == "form only" and payload["feasible"] is False
    out = run("formfind", "--preset", "study-1-10")
    assert out.returncode == 0 and "form only" in out.stdout and "abstract" in out.stdout, out.stdout[-800:]
    out = run("formfind", "--preset", "study-1-10", "--compute", "everything")
    assert out.returncode != 0 and "--compute" in out.stderr
    shape = json.loads(form.read_text())
    assert len(shape["nodes"]) == 180 and len(shape["struts"]) == 90 and len(shape["feet"]) == 9
    # a design file with overrides: a bad value names the field and exits 2
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"preset": "pavilion-2019-linear", "overrides": {"wale_stretch": 0.5}}))
    out = run("formfind", str(bad))
    assert out.returncode == 2 and "wale_stretch" in out.stderr


def test_preview_writes_a_png(tmp_path: Path) -> None:
    target = tmp_path / "shell.png"
    out = run("preview", "--preset", "study-1-10", "--out", str(target))
    assert out.returncode == 0, out.stderr
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_writes_the_bundle(tmp_path: Path) -> None:
    out = run("export", "--preset", "study-1-10", "--out", str(tmp_path), "--format", "manifest,assembly,glb",
              "--no-validate")
    assert out.returncode == 0, out.stderr
    names = {p.name for p in tmp_path.iterdir()}
    assert {"manifest.json", "struts.csv", "footings.csv", "insertion-order.csv", "assembly.png", "shell.glb"} <= names
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert len(manifest["pockets"]) == 180 and manifest["validation"]["status"] == "not run"
    assert "petal-1" in out.stdout and "machine time" in out.stdout
    zipped = run("export", "--preset", "study-1-10", "--out", str(tmp_path / "z"), "--format", "zip,knitout",
                 "--section", "petal-2", "--no-validate")
    assert zipped.returncode == 0, zipped.stderr
    import zipfile

    with zipfile.ZipFile(tmp_path / "z" / "study-1-10.zip") as zf:
        assert zf.namelist() == ["petal-2.k"]
        assert zf.read("petal-2.k").startswith(b";!knitout-2\n")


def test_export_errors_name_the_problem(tmp_path: Path) -> None:
    bad = run("export", "--preset", "study-1-10", "--out", str(tmp_path), "--format", "dxf")
    assert bad.returncode == 2 and "--format" in bad.stderr and "dxf" in bad.stderr
    design = tmp_path / "d.json"
    design.write_text(json.dumps({"preset": "pavilion-2019-linear",
                                  "overrides": {"machine": {"pockets_per_course": 1}}}))
    crowded = run("export", str(design), "--out", str(tmp_path / "x"), "--format", "knitout")
    assert crowded.returncode == 2
    assert "petal-1-upper" in crowded.stderr and "pockets_per_course" in crowded.stderr
    assert not (tmp_path / "x").exists()  # nothing half-written
    none = run("export", "--out", str(tmp_path))
    assert none.returncode == 2 and "--preset" in none.stderr


def test_optimize_json_and_bad_specs(tmp_path: Path) -> None:
    import os

    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps({"preset": "pavilion-2019-linear", "objective": "paper", "budget": 12, "seed": 2,
                                "variables": {"row_spacing": [0.45, 0.62], "column_spacing": [0.22, 0.34]}}))
    env = {**os.environ, "KNITSHELL_DATABASE_URL": f"sqlite:///{tmp_path / 'c.db'}"}
    done = subprocess.run([sys.executable, "-m", "service.cli", "optimize", str(spec), "--json", "--processes", "0"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    assert {"status", "evaluations", "best_value", "best_design", "best_metrics", "history"} <= set(result)
    assert result["status"] == "done" and result["evaluations"] == 12 == len(result["history"])
    metrics = result["best_metrics"]
    assert result["best_value"] == min(result["history"])
    assert result["best_value"] == metrics["pocket_intersections"] + 100 * max(0.0, metrics["petal_width"] - 1.25)
    assert result["best_objective"] == {"label": "paper objective (minimized)", "value": result["best_value"],
                                        "penalized": False}
    spec.write_text(json.dumps({"preset": "pavilion-2019-linear", "variables": {"colour": [0, 1]}, "budget": 0}))
    bad = subprocess.run([sys.executable, "-m", "service.cli", "optimize", str(spec)], capture_output=True,
                         text=True, cwd=ROOT, timeout=120, env=env)
    assert bad.returncode == 2 and "colour" in bad.stderr and "budget" in bad.stderr


def test_formfind_at_a_resolution_level_prints_its_levels_and_errors(tmp_path: Path) -> None:
    """``--resolution``: the weightless physical pavilion at 0.2 m, through level 0; a level the design
    cannot have is a message naming the field and exit 2."""
    design = tmp_path / "d.json"
    design.write_text(json.dumps({"preset": "pavilion-2019", "overrides": {"self_weight": False}}))
    out = run("formfind", str(design), "--compute", "form", "--resolution", "0.2", "--json")
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)["metrics"]
    assert metrics["membrane_resolution"] == 0.2 and metrics["membrane_nodes"] > 500
    assert [lv["membrane_resolution"] for lv in metrics["resolution_levels"]] == [None, 0.2]
    assert metrics["apex_height_error"] == abs(metrics["resolution_levels"][1]["apex_height"]
                                               - metrics["resolution_levels"][0]["apex_height"])
    table = run("formfind", str(design), "--compute", "form", "--resolution", "0.2")
    assert table.returncode == 0 and "resolution levels" in table.stdout and "apex_height_error" in table.stdout
    for value, words in (("0.001", "greater than or equal to 0.005"), ("0.006", "more than 60,000")):
        bad = run("formfind", str(design), "--resolution", value)
        assert bad.returncode == 2 and "membrane_resolution" in bad.stderr and words in bad.stderr, bad.stderr


def test_a_sweep_counts_its_verdicts_and_says_why_designs_failed(tmp_path: Path) -> None:
    """``sweep --json``: the counts by verdict add up, the failed designs' reasons are listed with their counts
    (an invalid point fails at once, with the field that makes it so), and the best shells all pass."""
    import os

    env = {**os.environ, "KNITSHELL_DATABASE_URL": f"sqlite:///{tmp_path / 'c.db'}"}
    done = subprocess.run([sys.executable, "-m", "service.cli", "sweep", "--vary", "wale_stretch=1.8:2.6",
                           "--vary", "course_stretch=1.8:2.4", "--n", "16", "--processes", "1", "--json"],
                          capture_output=True, text=True, cwd=ROOT, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    sweep = result["sweep"]
    assert sweep["done"] + sweep["failed"] == 16 and sweep["feasible"] == 0  # the sketch model is never feasible
    assert sweep["form_only"] + sweep["infeasible"] == sweep["done"]
    assert sum(f["count"] for f in result["failures"]) == sweep["failed"] > 0
    assert all("ends outside the petal outline" in f["reason"] for f in result["failures"])
    assert result["best"] and all(b["verdict"] == "form only" for b in result["best"])
    table = subprocess.run([sys.executable, "-m", "service.cli", "sweep", "--vary", "wale_stretch=1.8:2.6", "--n", "4",
                            "--processes", "1"], capture_output=True, text=True, cwd=ROOT, timeout=600, env=env)
    assert table.returncode == 0 and "form only" in table.stdout and "failed" in table.stdout, table.stdout


def test_version_presets_params_and_plain_help() -> None:
    version = run("--version")
    assert version.returncode == 0 and version.stdout.startswith("knitshell 0.") and "solver" in version.stdout
    presets = json.loads(run("presets", "--json").stdout)
    assert {"pavilion-2019", "pavilion-2019-linear"} <= {p["name"] for p in presets}
    assert next(p for p in presets if p["name"] == "pavilion-2019")["footing"] == "socket"
    rows = {r["name"]: r for r in json.loads(run("params", "--json").stdout)}
    assert rows["petal_length"]["unit"] == "m" and rows["cable_ea"]["unit"] == "N" and rows["n_petals"]["unit"] == ""
    assert rows["petal_length"]["bounds"] and "unit" in run("params").stdout
    for command in ("formfind", "params", "export", "sweep", "run"):
        assert "``" not in run(command, "--help").stdout, command
    assert "knitshell presets" in run("preset", "nope").stderr


def test_local_workers_stay_until_stopped_unless_told_to_leave_when_idle(tmp_path: Path,
                                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """``knitshell optimize`` keeps its workers for the whole campaign (``max_idle=None``): between batches they
    wait while the search chooses its next points. With ``max_idle`` a worker leaves by itself once idle that
    long (what the campaign's workers did after 3 s, leaving the driver to evaluate alone)."""
    import time

    from service.cli.common import local_workers

    monkeypatch.setenv("KNITSHELL_DATABASE_URL", f"sqlite:///{tmp_path / 'w.db'}")
    assert run("db", "upgrade").returncode == 0
    with local_workers(1, max_idle=None, quiet=True) as staying, local_workers(1, max_idle=1.0, quiet=True) as idle:
        deadline = time.monotonic() + 60
        while idle[0].poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        assert idle[0].returncode == 0  # left by itself, idle
        time.sleep(2.0)
        assert staying[0].poll() is None  # still there, idle for longer than the other took to leave
    assert staying[0].returncode is not None  # stopped with the command
