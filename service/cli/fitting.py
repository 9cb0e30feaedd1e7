"""Commands that fit a design to a surface: ``fit`` (inverse design toward a target mesh) and ``calibrate`` (a
design's parameters fitted to a 3D scan, with their uncertainties)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.markup import escape
from rich.table import Table

from service.cli.common import design_from, fail, out, read_input

__all__ = ["calibrate", "fit", "read_mesh"]

MESHES = (".ply", ".obj", ".stl", ".off", ".3dm")


def read_mesh(path: Path, *, faces: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(vertices, triangles or None) of a PLY, OBJ, STL or OFF file (trimesh) or a Rhino .3dm (rhino3dm: its meshes,
    else its point clouds). ``faces``: a surface is needed (a target), not a point cloud alone."""
    if not path.exists():
        fail(f"{path}: no such file")
    if path.suffix.lower() not in MESHES:
        fail(f"{path}: not a mesh or a point cloud ({', '.join(MESHES)})")
    if path.suffix.lower() == ".3dm":
        vertices, triangles = _read_3dm(path)
    else:
        import trimesh

        try:
            loaded: Any = trimesh.load(str(path), process=False)
        except Exception as exc:  # noqa: BLE001 - any reader's failure is the file's
            fail(f"{path}: could not read it ({exc})")
        if isinstance(loaded, trimesh.Scene):
            loaded = loaded.to_geometry() if hasattr(loaded, "to_geometry") else loaded.dump(concatenate=True)
        vertices = np.asarray(loaded.vertices, dtype=float)
        tri = getattr(loaded, "faces", None)
        triangles = np.asarray(tri, dtype=np.int64) if tri is not None and len(tri) else None
    if faces and (triangles is None or not len(triangles)):
        fail(f"{path}: a surface is needed (triangles); it holds points only")
    if not len(vertices) or not np.all(np.isfinite(vertices)):
        fail(f"{path}: no finite points")
    return vertices, triangles


def _read_3dm(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    import rhino3dm

    model: Any = rhino3dm.File3dm.Read(str(path))
    if model is None:
        fail(f"{path}: not a Rhino .3dm file")
    points: list[list[float]] = []
    tris: list[list[int]] = []
    for obj in model.Objects:
        geo: Any = obj.Geometry
        if isinstance(geo, rhino3dm.Mesh):
            mesh: Any = geo
            base = len(points)
            points += [[v.X, v.Y, v.Z] for v in mesh.Vertices]
            for k in range(len(mesh.Faces)):
                a, b, c, d = mesh.Faces[k]
                tris.append([base + a, base + b, base + c])
                if d != c:
                    tris.append([base + a, base + c, base + d])
        elif isinstance(geo, rhino3dm.PointCloud):
            points += [[p.X, p.Y, p.Z] for p in geo.GetPoints()]
    return np.asarray(points, dtype=float).reshape(-1, 3), (np.asarray(tris, dtype=np.int64) if tris else None)


DesignOpt = Annotated[Path | None, typer.Option("--design", help="the design JSON the fit starts from")]
PresetOpt = Annotated[str | None, typer.Option("--preset", help="...or a named design")]
AsJson = Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")]
Evaluations = Annotated[int, typer.Option("--max-evaluations", min=1, max=500,
                                          help="form-findings at most (each with its gradient)")]


def _names(option: str, value: str) -> list[str]:
    names = [n.strip() for n in value.split(",") if n.strip()]
    if not names:
        fail(f"{option}: name at least one continuous design parameter, e.g. {option} cable_ea,anisotropy")
    return names


def fit(
    target: Annotated[Path, typer.Argument(help="the target surface: PLY, OBJ, STL, OFF or .3dm mesh, in the "
                                                "shell's frame (m, on the floor, the hub over the origin)")],
    vary: Annotated[str, typer.Option("--vary", help="comma-separated continuous design parameters to fit")],
    design_file: DesignOpt = None,
    preset_name: PresetOpt = None,
    max_evaluations: Evaluations = 30,
    as_json: AsJson = False,
    out_file: Annotated[Path | None, typer.Option("--out", help="write the fitted design JSON here")] = None,
    constraint: Annotated[list[str] | None, typer.Option(
        "--constraint", help="METRIC>=VALUE or METRIC<=VALUE on a continuous metric of the form (repeatable), e.g. "
                             "min_opening_height>=2.5")] = None,
) -> None:
    """Inverse design: the parameters whose form lies nearest a target surface (least squares on the form's
    distances to it, with the form's gradients: a bounded Gauss-Newton; under constraints, a trust region with them
    linearized)."""
    from core.explore.fit import fit_to_target
    from core.explore.gradients import NotDifferentiable
    from core.explore.objective import apply_point

    names = _names("--vary", vary)
    limits = _constraints(constraint or [])
    design = design_from(read_input(design_file, preset_name)[0])
    vertices, triangles = read_mesh(target, faces=True)
    assert triangles is not None
    try:
        result = fit_to_target(design, names, vertices, triangles, max_evaluations=max_evaluations,
                               constraints=limits or None)
    except KeyError as exc:
        fail(f"--vary: {exc.args[0]}")
    except NotDifferentiable as exc:
        fail(f"--vary: {exc}")
    fitted = apply_point(design.model_dump(mode="json"), result.parameters)
    if out_file is not None:
        out_file.write_text(json.dumps({"design": fitted}, indent=1))
    if as_json:
        sys.stdout.write(json.dumps(result.as_json()) + "\n")
        return
    table = Table("parameter", "start", "fitted", title=f"fitted to {target.name} ({result.evaluations} evaluations)")
    start = design.model_dump()
    from core.explore.objective import point_of

    before = point_of(start, names) or {}
    for name in names:
        table.add_row(name, f"{before.get(name, float('nan')):.6g}", f"{result.parameters[name]:.6g}")
    out.print(table)
    out.print(f"RMS distance of the form to the target: {result.rms * 1e3:.2f} mm ({escape(result.message)})")


def _constraints(given: list[str]) -> dict[str, list[Any]]:
    """``--constraint`` options as a fit's constraints; exits 2 naming the one that is malformed."""
    import re

    from core.shell.scorecard import METRICS

    known = {m.name for m in METRICS if m.kind == "float"}
    out: dict[str, list[Any]] = {}
    for text in given:
        found = re.fullmatch(r"\s*([a-z_]+)\s*(>=|<=)\s*([-+0-9.eE]+)\s*", text)
        if found is None:
            fail(f"--constraint: {text!r} is not METRIC>=VALUE or METRIC<=VALUE")
        name, op, value = found.groups()
        if name not in known:
            fail(f"--constraint: {name!r} is no continuous metric (e.g. min_opening_height, apex_height)")
        try:
            out[name] = [op, float(value)]
        except ValueError:
            fail(f"--constraint: {value!r} is not a number")
    return out


def calibrate(
    scan: Annotated[Path, typer.Argument(help="the 3D scan: PLY, OBJ, STL, OFF or .3dm (points or a mesh; m)")],
    fit_names: Annotated[str, typer.Option("--fit", help="comma-separated continuous design parameters to fit "
                                                         "(e.g. cable_ea,anisotropy or knit.plies)")],
    design_file: DesignOpt = None,
    preset_name: PresetOpt = None,
    max_evaluations: Evaluations = 30,
    as_json: AsJson = False,
    plot: Annotated[Path | None, typer.Option("--plot", help="write the residual on the surface here (PNG)")] = None,
) -> None:
    """Calibrate a design to a 3D scan of the built shell: the scan registered to the form (a rigid motion), the
    parameters fitted by Gauss-Newton on the points' distances to the form, each with its standard error and 95 %
    interval."""
    from core.explore.fit import calibrate as run
    from core.explore.gradients import NotDifferentiable

    names = _names("--fit", fit_names)
    design = design_from(read_input(design_file, preset_name)[0])
    points, _ = read_mesh(scan, faces=False)
    try:
        result = run(design, names, points, max_evaluations=max_evaluations)
    except KeyError as exc:
        fail(f"--fit: {exc.args[0]}")
    except (NotDifferentiable, ValueError) as exc:
        fail(f"--fit: {exc}")
    if plot is not None:
        _plot(result.points, result.residuals, plot, f"{scan.name}: {len(points)} points, RMS "
                                                     f"{result.rms * 1e3:.2f} mm")
    if as_json:
        sys.stdout.write(json.dumps(result.as_json()) + "\n")
        return
    table = Table("parameter", "fitted", "standard error", "95 % interval",
                  title=f"calibrated to {scan.name} ({len(points)} points, {result.evaluations} evaluations)")
    for name in names:
        lo, hi = result.interval[name]
        table.add_row(name, f"{result.parameters[name]:.6g}", f"{result.standard_error[name]:.3g}",
                      f"{lo:.6g} to {hi:.6g}")
    out.print(table)
    out.print(f"RMS distance of the scan to the form: {result.rms * 1e3:.2f} mm ({escape(result.message)})")


def _plot(points: np.ndarray, residuals: np.ndarray, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    limit = float(np.percentile(np.abs(residuals), 99)) * 1e3 or 1.0
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), gridspec_kw={"width_ratios": [1, 1.4]})
    kw: dict[str, Any] = dict(c=residuals * 1e3, cmap="coolwarm", vmin=-limit, vmax=limit, s=3)
    axes[0].scatter(points[:, 0], points[:, 1], **kw)
    axes[0].set_aspect("equal")
    axes[0].set_title("plan")
    sc = axes[1].scatter(points[:, 0], points[:, 2], **kw)
    axes[1].set_aspect("equal")
    axes[1].set_title("side (x, z)")
    fig.colorbar(sc, ax=axes, label="scan to form, mm (positive: outside)")
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
