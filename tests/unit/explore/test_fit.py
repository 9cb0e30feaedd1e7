"""Inverse design and calibration to a scan (issue 36, items 3 and 4), on targets and scans made from hidden
parameters: the fit must find them (a target the model reaches), and a scan's noisy, holed, moved points must give
intervals that hold the truth."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from typer.testing import CliRunner

from core.explore.fit import calibrate, closest_points, fit_to_target, form_surface
from core.explore.gradients import GRADIENT_SOLVER
from core.explore.objective import apply_point
from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.presets import preset

HIDDEN = {"cable_ea": 5000.0, "anisotropy": 2.3}
"""The hidden membrane stiffnesses (the preset has 100,000 N and 3.0): the paper's calibration fitted these."""


def _hidden_surface() -> tuple[dict, np.ndarray, np.ndarray]:  # type: ignore[type-arg]
    base = preset("pavilion-2019-linear").model_dump()
    ev = evaluate(Design(**apply_point(base, HIDDEN)), compute="form", solver=GRADIENT_SOLVER)
    vertices, triangles = form_surface(ev)
    return base, vertices, triangles


def _scan(vertices: np.ndarray, triangles: np.ndarray, seed: int, noise: float, n: int = 3000
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points on the surface (uniform by area), a hole of 0.8 m radius cut out, Gaussian noise, then a rigid
    motion: (scan, its rotation, its translation)."""
    rng = np.random.default_rng(seed)
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    k = rng.choice(len(triangles), size=n, p=area / area.sum())
    u = rng.random((n, 2))
    u[u.sum(axis=1) > 1] = 1 - u[u.sum(axis=1) > 1]
    pts = a[k] + u[:, :1] * (b[k] - a[k]) + u[:, 1:] * (c[k] - a[k])
    pts = pts[np.linalg.norm(pts - pts[0], axis=1) > 0.8]
    pts = pts + rng.normal(0.0, noise, pts.shape)
    rot = Rotation.from_euler("zx", rng.uniform(-8, 8, 2), degrees=True).as_matrix()
    move = rng.uniform(-0.5, 0.5, 3)
    return pts @ rot.T + move, rot, move


def test_nearest_points_on_a_mesh_are_trimeshs() -> None:
    import trimesh

    rng = np.random.default_rng(4)
    _, vertices, triangles = _hidden_surface()
    points = vertices[rng.integers(0, len(vertices), 400)] + rng.normal(0, 0.3, (400, 3))
    q, t, w = closest_points(points, vertices, triangles)
    theirs, distance, _ = trimesh.proximity.closest_point_naive(trimesh.Trimesh(vertices, triangles, process=False),
                                                                points)
    np.testing.assert_allclose(np.linalg.norm(points - q, axis=1), distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(q, theirs, atol=1e-6)  # the same point (ties between triangles: the same place)
    np.testing.assert_allclose(np.einsum("ij,ijk->ik", w, vertices[triangles[t]]), q, atol=1e-12)
    assert np.all(w >= -1e-12) and np.allclose(w.sum(axis=1), 1.0)


def test_inverse_design_finds_the_hidden_parameters_of_a_reachable_target() -> None:
    base, vertices, triangles = _hidden_surface()
    fit = fit_to_target(base, list(HIDDEN), vertices, triangles)
    assert fit.rms < 1e-6, fit  # the issue asks 1 cm
    reached = next(k for k, h in enumerate(fit.history, 1) if h["rms"] is not None and h["rms"] <= 0.01)
    assert reached <= 6, fit.history  # 1 cm in 4 evaluations measured; RBFOpt took 59 (benchmarks.inverse)
    for name, value in HIDDEN.items():
        assert fit.parameters[name] == pytest.approx(value, rel=1e-6)
    first = fit.history[0]["rms"]
    assert first > 0.01  # the start is far from it: centimetres off


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_calibration_to_a_noisy_holed_moved_scan_brackets_the_truth(seed: int) -> None:
    base, vertices, triangles = _hidden_surface()
    noise = 0.002
    scan, rot, move = _scan(vertices, triangles, seed, noise)
    cal = calibrate(base, list(HIDDEN), scan)
    for name, value in HIDDEN.items():
        lo, hi = cal.interval[name]
        assert lo <= value <= hi, (name, value, cal.interval[name])
        assert cal.standard_error[name] < 0.05 * value  # the scan pins them: a few per cent at most
    assert cal.rms == pytest.approx(noise, rel=0.2)  # what is left is the scan's noise
    # the registration undid the scan's motion, up to a turn of the shell's symmetry (three petals)
    undone = cal.rotation @ rot
    turns = round(np.degrees(np.arctan2(undone[1, 0], undone[0, 0])) / 120.0)
    left = Rotation.from_euler("z", -120.0 * turns, degrees=True).as_matrix() @ undone
    assert np.degrees(Rotation.from_matrix(left).magnitude()) < 0.1
    np.testing.assert_allclose(cal.rotation @ move + cal.translation, 0.0, atol=0.01)


@pytest.mark.slow
def test_fit_and_calibrate_on_the_command_line(tmp_path: Path) -> None:
    import trimesh

    from service.cli import app

    base, vertices, triangles = _hidden_surface()
    trimesh.Trimesh(vertices, triangles, process=False).export(tmp_path / "target.obj")
    scan, _, _ = _scan(vertices, triangles, 3, 0.002, n=1500)
    trimesh.PointCloud(scan).export(tmp_path / "scan.ply")
    (tmp_path / "d.json").write_text(json.dumps({"design": base}))
    runner = CliRunner()
    done = runner.invoke(app, ["fit", str(tmp_path / "target.obj"), "--design", str(tmp_path / "d.json"),
                               "--vary", "cable_ea,anisotropy", "--json", "--out", str(tmp_path / "fitted.json")])
    assert done.exit_code == 0, done.output
    assert json.loads(done.stdout)["rms"] < 1e-6
    assert json.loads((tmp_path / "fitted.json").read_text())["design"]["cable_ea"] == pytest.approx(5000.0, rel=1e-6)
    done = runner.invoke(app, ["calibrate", str(tmp_path / "scan.ply"), "--design", str(tmp_path / "d.json"),
                               "--fit", "cable_ea,anisotropy", "--plot", str(tmp_path / "residual.png")])
    assert done.exit_code == 0, done.output
    assert "95 % interval" in done.output and (tmp_path / "residual.png").stat().st_size > 10_000
    import rhino3dm  # the same target as a Rhino mesh

    mesh = rhino3dm.Mesh()
    for v in vertices:
        mesh.Vertices.Add(*map(float, v))
    for a, b, c in triangles:
        mesh.Faces.AddFace(int(a), int(b), int(c))
    model = rhino3dm.File3dm()
    model.Objects.AddMesh(mesh)
    model.Write(str(tmp_path / "target.3dm"), 7)
    done = runner.invoke(app, ["fit", str(tmp_path / "target.3dm"), "--design", str(tmp_path / "d.json"),
                               "--vary", "cable_ea,anisotropy", "--json"])
    assert done.exit_code == 0, done.output
    assert json.loads(done.stdout)["parameters"]["anisotropy"] == pytest.approx(2.3, rel=1e-5)
    bad = runner.invoke(app, ["calibrate", str(tmp_path / "scan.ply"), "--preset", "pavilion-2019-linear",
                              "--fit", "n_petals"])
    assert bad.exit_code == 2 and "n_petals is an integer parameter" in bad.output
    bad = runner.invoke(app, ["fit", str(tmp_path / "scan.ply"), "--preset", "pavilion-2019-linear",
                              "--vary", "cable_ea"])
    assert bad.exit_code == 2 and "a surface is needed" in bad.output
    held = runner.invoke(app, ["fit", str(tmp_path / "target.obj"), "--design", str(tmp_path / "d.json"),
                               "--vary", "cable_ea,anisotropy", "--json", "--constraint", "apex_height<=3.2"])
    assert held.exit_code == 0, held.output
    fitted = Design(**apply_point(base, json.loads(held.stdout)["parameters"]))
    assert evaluate(fitted, compute="form").metrics["apex_height"] <= 3.2 + 1e-6
    for wrong, says in (("apex_height>3", "is not METRIC>=VALUE"), ("colour<=1", "is no continuous metric")):
        bad = runner.invoke(app, ["fit", str(tmp_path / "target.obj"), "--design", str(tmp_path / "d.json"),
                                  "--vary", "cable_ea", "--constraint", wrong])
        assert bad.exit_code == 2 and says in bad.output, bad.output


@pytest.mark.slow
def test_inverse_design_under_a_constraint_ends_on_it_at_the_nearest_form_along_it() -> None:
    """The reachable target with the apex held 5 cm below the target's: the fit ends on the constraint, and no form
    on the constraint is nearer the target. Checked by a scan along the constraint made of whole evaluations: for
    each anisotropy, the cable stiffness that puts the apex at its limit by scipy's brentq, and that form's
    distance. A constraint the target already meets changes nothing: the hidden parameters come back."""
    from scipy.optimize import brentq

    from core.explore.fit import distance_to_target

    base, vertices, triangles = _hidden_surface()
    apex = evaluate(Design(**apply_point(base, HIDDEN)), compute="form").metrics["apex_height"]
    loose = fit_to_target(base, list(HIDDEN), vertices, triangles, constraints={"apex_height": ["<=", apex + 0.05]})
    assert loose.rms < 1e-6 and loose.parameters["cable_ea"] == pytest.approx(HIDDEN["cable_ea"], rel=1e-4)
    limit = apex - 0.05
    fit = fit_to_target(base, list(HIDDEN), vertices, triangles, constraints={"apex_height": ["<=", limit]})
    assert fit.evaluations <= 20, fit.history
    ends = evaluate(Design(**apply_point(base, fit.parameters)), compute="form", solver=GRADIENT_SOLVER)
    assert ends.metrics["apex_height"] == pytest.approx(limit, abs=1e-6)

    def on_limit(anisotropy: float) -> float:
        def above(ea: float) -> float:
            m = evaluate(Design(**apply_point(base, {"cable_ea": ea, "anisotropy": anisotropy})), compute="form",
                         solver=GRADIENT_SOLVER)
            return float(m.metrics["apex_height"]) - limit

        ea = brentq(above, 20000.0, 150000.0, xtol=1e-3)
        ev = evaluate(Design(**apply_point(base, {"cable_ea": ea, "anisotropy": anisotropy})), compute="form",
                      solver=GRADIENT_SOLVER)
        return distance_to_target(ev, vertices, triangles)

    a = fit.parameters["anisotropy"]
    scan = [on_limit(a + da) for da in (-0.1, -0.03, 0.03, 0.1)]
    assert fit.rms <= min(scan) * (1 + 1e-6), (fit.rms, scan)
