"""Commands on one design: form-find, parameters, presets, preview, export."""

from __future__ import annotations

import dataclasses
import json
import re
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from core.shell.scorecard import by_name, metrics_of_stage
from service.cli.common import database, design_from, err, fail, out, read_input

if TYPE_CHECKING:
    from core.shell.design import Design

__all__ = ["export", "formfind", "knitcheck", "params", "preset", "preview"]

FileArg = Annotated[Path | None, typer.Argument(help="design JSON")]
PresetOpt = Annotated[str | None, typer.Option("--preset", help="a named design")]
ResolutionOpt = Annotated[float | None, typer.Option(
    "--resolution", help="membrane resolution, m: the membrane meshed at about this edge length and form-found "
                         "through its coarser levels, which give each metric's error estimate (physical model)")]


def formfind(
    file: Annotated[Path | None, typer.Argument(
        help="problem JSON: {\"network\": ..., \"solver\": ...}, or a design / {\"design\": ...}")] = None,
    preset_name: PresetOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the result JSON on stdout")] = False,
    out_file: Annotated[Path | None, typer.Option("--out", help="write the result (or the form) JSON here")] = None,
    compute: Annotated[str, typer.Option(
        "--compute", help="last stage: pattern, fabrication, form, structure (load cases and the structural "
                          "verdict)")] = "structure",
    resolution: ResolutionOpt = None,
    gradient_of: Annotated[str | None, typer.Option(
        "--gradients", help="comma-separated continuous design parameters (as a campaign names them: "
                            "course_stretch, wale_strut_lengths[0], knit.plies): the derivative of every form "
                            "metric with respect to each, at the form (found to 1e-10)")] = None,
) -> None:
    """Form-find a network of struts and cables, or a shell design, to static equilibrium."""
    data, _ = read_input(file, preset_name)
    if isinstance(data, dict) and "network" in data:
        _formfind_network(data, as_json, out_file)
        return
    from core.shell.evaluation import Compute, evaluate

    if compute not in {c.value for c in Compute}:
        fail(f"--compute: must be one of {', '.join(c.value for c in Compute)}, got {compute!r}")
    design = design_from(data, resolution)
    if gradient_of is not None:
        _gradients(design, gradient_of, as_json)
        return
    ev = evaluate(design, compute=compute)
    payload = {"verdict": ev.verdict, "feasible": ev.feasible, "reasons": ev.reasons, "metrics": ev.metrics}
    if out_file is not None:
        out_file.write_text(json.dumps(ev.form_json()))
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
        return
    _print_metrics(ev.metrics)
    colour = {"feasible": "green", "infeasible": "red"}.get(str(ev.verdict), "yellow")
    out.print(f"[{colour}]{escape(ev.verdict_text())}[/]")


def _gradients(design: Any, names: str, as_json: bool) -> None:
    """``formfind --gradients``: the form's metrics and their derivatives, as JSON or a table."""
    from core.explore.gradients import NotDifferentiable, gradients

    parameters = [p.strip() for p in names.split(",") if p.strip()]
    if not parameters:
        fail("--gradients: name at least one design parameter, e.g. --gradients course_stretch,row_spacing")
    try:
        g = gradients(design, parameters)
    except KeyError as exc:
        fail(f"--gradients: {exc.args[0]} (a numeric design field, a tuple entry such as wale_strut_lengths[0], "
             "or knit.<field>)")
    except NotDifferentiable as exc:
        fail(f"--gradients: {exc}")
    if as_json:
        sys.stdout.write(json.dumps(g.as_json()) + "\n")
        return
    table = Table("metric", "value", *(f"d / d {p}" for p in parameters),
                  title="the form's metrics and their derivatives (SI units over the parameter's)")
    for metric, row in g.gradient.items():
        table.add_row(metric, f"{g.metrics.get(metric, float('nan')):.6g}", *(f"{row[p]:.6g}" for p in parameters))
    out.print(table)
    out.print("differentiable" if g.differentiable else f"[yellow]one-sided: {escape('; '.join(g.kinks))}[/]")


STRUCTURAL = tuple(n for n in metrics_of_stage("structure") if by_name(n).kind != "dict")
"""The structure stage's scalar metrics, grouped in a table of their own (from the score card)."""


def _print_metrics(metrics: Mapping[str, Any]) -> None:
    """The form's metrics, then the structural ones grouped, then one row per load case."""
    table = Table(title="shell metrics (SI units)", show_header=False)
    for key, value in metrics.items():
        if key in STRUCTURAL or key in ("load_cases", "resolution_levels", "dead_load_parts"):
            continue
        if isinstance(value, float):
            value = f"{value:.4g}"
        elif isinstance(value, list):
            value = ", ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in value)
        table.add_row(key, str(value))
    out.print(table)
    parts = metrics.get("dead_load_parts")
    if parts:
        dead = Table("tubes", "sleeves", "end caps", "body yarn", "pocket yarn", "total", "weight",
                     title="dead load (kg; weight N)")
        dead.add_row(*(f"{parts[k]:.3f}" for k in ("tubes_kg", "sleeves_kg", "end_caps_kg", "body_yarn_kg",
                                                    "pocket_yarn_kg", "total_kg")), f"{parts['total_n']:.1f}")
        out.print(dead)
    levels = metrics.get("resolution_levels") or []
    if levels:
        cols = ["membrane_nodes", "status", "solve_ms", "apex_height", "min_opening_height", "max_knit_tension"]
        per_level = Table("membrane_resolution", *cols, title="resolution levels, coarsest first (m, N/m, ms)")
        for lv in levels:
            per_level.add_row(str(lv["membrane_resolution"] or "level 0"), *(
                f"{lv[k]:.4g}" if isinstance(lv.get(k), float) else str(lv.get(k)) for k in cols))
        out.print(per_level)
    if "structurally_sound" not in metrics:
        return
    structural = Table(title="structure (N, m; utilizations are demand / design capacity)", show_header=False)
    for key in STRUCTURAL:
        value = metrics.get(key)
        structural.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    out.print(structural)
    cases = metrics.get("load_cases") or {}
    if cases:
        cols = ["stands", "max_displacement", "max_strut_utilization", "max_membrane_utilization", "max_uplift"]
        per_case = Table("load case", *cols, "why", title="load cases (demands only from cases that stand)")
        for name, c in cases.items():
            per_case.add_row(name, *(f"{c[k]:.3g}" if isinstance(c[k], float) else str(c[k]) for k in cols),
                             c.get("why", "")[:60])
        out.print(per_case)


def _formfind_network(data: dict[str, Any], as_json: bool, out_file: Path | None) -> None:
    from core.engine.problem import InputError, parse_problem, solve_problem
    from core.engine.solver import Status

    try:
        result = solve_problem(parse_problem(data))
    except InputError as exc:
        fail("invalid input\n  " + "\n  ".join(exc.problems))
    payload = result.to_dict()
    if out_file is not None:
        out_file.write_text(json.dumps(payload))
    if as_json:
        sys.stdout.write(json.dumps(payload) + "\n")
    else:
        _print_summary(payload)
    if result.status == Status.INVALID_INPUT:
        raise typer.Exit(2)


def _print_summary(payload: dict[str, Any]) -> None:
    table = Table(title="form-finding", show_header=False)
    for key in ("status", "message", "iterations", "newton_iterations", "residual_abs",
                "residual_rel", "solve_ms", "stable", "min_stiffness_eigenvalue"):
        value = payload[key]
        if isinstance(value, float):
            value = f"{value:.6g}"
        table.add_row(key, str(value))
    forces = [m["force"] for m in payload["members"]]
    table.add_row("members", f"{len(forces)} (force {min(forces):.4g} .. {max(forces):.4g} N)")
    table.add_row("nodes", str(len(payload["nodes"])))
    out.print(table)


UNITS = ("m", "mm", "m^2", "N", "N/m", "N m", "N/m^2", "Pa", "kg", "kg/m", "kg/m^2", "kg/m^3", "degrees", "s",
         "m/s", "1/m")
"""The units a design field's description may end with (``..., m``): the ``params`` table's unit column."""


_UNIT = re.compile(r",\s*(" + "|".join(re.escape(u) for u in sorted(UNITS, key=len, reverse=True))
                   + r")(?=\s*(?:\(|;|\.|$))")


def _unit(description: str) -> str:
    """The unit a description states after a comma (``physical length, m``), or "" (a count, a ratio, a
    choice)."""
    found = _UNIT.findall(description)
    return found[-1] if found else ""


def params(schema: Annotated[bool, typer.Option("--schema", help="print the JSON schema")] = False,
           as_json: Annotated[bool, typer.Option("--json", help="print the table as JSON")] = False) -> None:
    """The design parameters: names, defaults, units, bounds (--schema for the JSON schema)."""
    from core.shell.design import Design

    if schema:
        sys.stdout.write(json.dumps(Design.model_json_schema(), indent=1) + "\n")
        return
    rows = []
    for name, f in Design.model_fields.items():
        # annotated-types bounds (Ge, Le, Gt, MinLen...) are slotted dataclasses: read their fields
        bounds = {b.name: getattr(m, b.name) for m in f.metadata if dataclasses.is_dataclass(m)
                  for b in dataclasses.fields(m)}
        default = f.get_default(call_default_factory=True)
        nested = hasattr(default, "model_fields")  # a part of the design (the strut section, the knit...)
        rows.append({"name": name, "default": default.model_dump(mode="json") if nested else default,
                     "unit": _unit(f.description or ""), "bounds": bounds, "description": f.description or "",
                     **({"type": type(default).__name__} if nested else {})})
    if as_json:
        sys.stdout.write(json.dumps(rows, default=str) + "\n")
        return
    table = Table(title="design parameters")
    for col in ("name", "default", "unit", "bounds", "description"):
        table.add_column(col, overflow="fold")
    for r in rows:
        shown = f"{r['type']} (knitshell params --schema)" if "type" in r else str(r["default"])
        table.add_row(r["name"], shown, r["unit"], " ".join(f"{k} {v}" for k, v in r["bounds"].items()),
                      r["description"])
    out.print(table)


def presets(as_json: Annotated[bool, typer.Option("--json", help="print the list as JSON")] = False) -> None:
    """The named designs (knitshell preset NAME prints one), with what each is."""
    from core.shell.presets import PRESETS
    from core.shell.presets import preset as get

    rows = []
    for name in sorted(PRESETS):
        d = get(name)
        rows.append({"name": name, "membrane_model": d.membrane_model, "n_petals": d.n_petals, "feet": d.feet,
                     "footing": d.footing.kind, "self_weight": d.weighted})
    if as_json:
        sys.stdout.write(json.dumps(rows) + "\n")
        return
    table = Table(title="presets")
    for col in rows[0]:
        table.add_column(col)
    for r in rows:
        table.add_row(*[str(v) for v in r.values()])
    out.print(table)


def preset(name: Annotated[str, typer.Argument(help="preset name")]) -> None:
    """Print a complete named design as JSON."""
    from core.shell.presets import PRESETS
    from core.shell.presets import preset as get

    if name not in PRESETS:
        fail(f"unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))} (knitshell presets lists them)")
    sys.stdout.write(get(name).model_dump_json(indent=1) + "\n")


def preview(
    file: FileArg = None,
    preset_name: PresetOpt = None,
    out_file: Annotated[Path, typer.Option("--out", help="PNG to write")] = Path("shell.png"),
) -> None:
    """Picture of the form-found shell (perspective, plan) and its flat pattern."""
    data, _ = read_input(file, preset_name)
    from core.shell.evaluation import Compute, evaluate
    from core.shell.preview import preview_png

    design = design_from(data)
    ev = evaluate(design, compute=Compute.wanted_by(design))
    assert ev.cable_net is not None and ev.result is not None
    m = ev.metrics
    title = (f"{preset_name or file}: apex {m['apex_height']:.2f} m, footprint {m['footprint_diameter']:.2f} m, "
             f"openings >= {m['min_opening_height']:.2f} m, {ev.verdict}")
    out_file.write_bytes(preview_png(ev.pattern, ev.cable_net, ev.result, title, ev.structure))
    out.print(f"wrote {out_file}")


def export(
    file: FileArg = None,
    preset_name: PresetOpt = None,
    shell: Annotated[int | None, typer.Option("--shell", help="a catalog shell id (KNITSHELL_DATABASE_URL)")] = None,
    out_dir: Annotated[Path, typer.Option("--out", help="directory to write")] = Path("export"),
    formats: Annotated[str, typer.Option("--format", help="comma-separated: all, zip, knitout, stitchmap, "
                                         "manifest, assembly, obj, glb, 3dm, compas, speckle, dat (all = every "
                                         "format but dat, which takes about a minute a small section)")] = "all",
    section: Annotated[list[str], typer.Option(help="only these sections (repeatable)")] = [],  # noqa: B006
    validate: Annotated[bool | None, typer.Option(
        "--validate/--no-validate",
        help="run the knitout on knitout-interpreter (default: when the programs are small enough)")] = None,
    resolution: ResolutionOpt = None,
    as_json: Annotated[bool, typer.Option("--json", help="print what was written as JSON")] = False,
    speckle_project: Annotated[str | None, typer.Option(
        "--speckle-project", help="also send the shell's Speckle objects to this project id of the Speckle server "
                                  "KNITSHELL_SPECKLE_URL (token KNITSHELL_SPECKLE_TOKEN), as a new version of "
                                  "--speckle-model")] = None,
    speckle_model: Annotated[str, typer.Option("--speckle-model", help="the Speckle model (created when the project "
                                                                       "has none of that name)")] = "knitshell",
) -> None:
    """Knit files, manifest, assembly documents and geometry of a shell, into a directory (``--resolution``:
    its form found at that membrane resolution first; the manifest says which level and its error)."""
    from core.knit.plan import KnitPlanError
    from service.export.bundle import export_shell, zip_bundle

    if sum(x is not None for x in (file, preset_name, shell)) != 1:
        fail("give a FILE, --preset NAME or --shell ID (one of them)")
    wanted, as_zip = _formats(formats)
    speckle = _speckle_server() if speckle_project is not None else None
    if speckle is not None:
        wanted.add("speckle")
    if shell is not None:
        design, name = _design_of_shell(shell), f"shell-{shell}"
        if resolution is not None:
            design = design_from(design.model_dump(mode="json"), resolution)
    else:
        data, name = read_input(file, preset_name)
        design = design_from(data, resolution)
    doing = f"exporting {name} (knit plan, knitout, files; the interpreter check can take minutes)"
    if not err.is_terminal:  # no spinner off a terminal: say it once, then each stage as a line
        err.print(doing + "...", highlight=False, soft_wrap=True)
    with err.status(doing) as status:
        try:
            result = export_shell(design, wanted, sections=set(section) or None, validate=validate, name=name,
                                  progress=_export_progress(status))
        except (KnitPlanError, ValueError) as exc:
            fail(f"cannot export {name}: {exc}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if as_zip:
        (out_dir / f"{name}.zip").write_bytes(zip_bundle(result.files))
    else:
        for fname, blob in result.files.items():
            (out_dir / fname).write_bytes(blob)
    if speckle is not None and speckle_project is not None:
        _send_speckle(speckle, result.files["shell.speckle.json"].decode(), speckle_project, speckle_model, name)
    if _report(name, out_dir, as_zip, sorted(result.files), result.manifest, as_json):
        raise typer.Exit(1)
    if wanted == {"dat"} and not any(f.endswith(".dat") for f in result.files):
        fail("no DAT written (the reasons above)", code=1)


def _check_progress() -> Any:
    """A knitout check's progress as lines: one when a program finishes, else one every 15 s."""
    started = time.monotonic()
    last = [-1, started]

    def shown(done: int, total: int) -> None:
        if done != last[0] or time.monotonic() - last[1] >= 15:
            err.print(f"  {done} of {total} programs run ({time.monotonic() - started:.0f} s)", highlight=False)
            last[:] = [done, time.monotonic()]

    return shown


def _export_progress(status: Any) -> Any:
    """An export's progress: the spinner's text on a terminal; off one, a line per stage (the interpreter check's
    count of programs run at most every 15 s)."""
    last_kind, last_time = [""], [0.0]

    def report(fraction: float, stage: str) -> None:
        text = f"{100 * fraction:3.0f} % {stage}"
        if err.is_terminal:
            status.update(text)
            return
        now = time.monotonic()
        kind = stage.split(":")[0]
        if kind != last_kind[0] or now - last_time[0] >= 15:
            err.print(text, highlight=False, soft_wrap=True)
            last_kind[0], last_time[0] = kind, now

    return report


def knitcheck(
    files: Annotated[list[Path], typer.Argument(help="knitout programs (.k)", exists=True, dir_okay=False)],
    needles: Annotated[int | None, typer.Option(
        "--needles", min=1, max=10_000,
        help="needles a bed of the machine the programs run on (default: the ';knitshell bed:' line of each "
             "program, else the interpreter's 540)")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the verdicts as JSON")] = False,
) -> None:
    """Run knitout programs on the independent knitout interpreter (knitout-interpreter, CMU's rules on a
    virtual V-bed) on a bed as wide as the one each program is laid on; exit 1 when one fails. About 3,000
    instructions a second: a small section takes seconds, a full-size pavilion section a quarter of an hour."""
    from core.knit.knitout import bed_of
    from service.export.knitcheck import validate_programs

    texts = {f.name: f.read_text() for f in files}
    beds = {name: needles or bed_of(text) or 540 for name, text in texts.items()}
    results: dict[str, Any] = {}
    for bed in sorted(set(beds.values())):
        group = {name: text for name, text in texts.items() if beds[name] == bed}
        size = sum(text.count("\n") for text in group.values())
        err.print(f"checking {len(group)} program(s), {size:,} lines, on a {bed}-needle bed...", highlight=False)
        results.update(validate_programs(group, bed, progress=_check_progress())["programs"])
    failed = [name for name, r in results.items() if not r["ok"]]
    if as_json:
        sys.stdout.write(json.dumps({"status": "failed" if failed else "passed", "needles": beds,
                                     "programs": results}, default=str) + "\n")
    else:
        for name, r in results.items():
            verdict = "ok" if r["ok"] else f"FAILED: {r['error']}"
            out.print(f"{name} ({beds[name]} needles): {verdict}", highlight=False, soft_wrap=True)
    if failed:
        raise typer.Exit(1)


def _report(name: str, out_dir: Path, as_zip: bool, files: list[str], m: dict[str, Any], as_json: bool) -> bool:
    """What an export wrote, as a table or as JSON; True when its knitout check failed."""
    failed = bool(m) and m.get("validation", {}).get("status") == "failed"
    if as_json:
        sys.stdout.write(json.dumps({
            "name": name, "out": str(out_dir), "zip": as_zip, "files": [f"{name}.zip"] if as_zip else files,
            "validation": m.get("validation"), "dat": m.get("dat"), "sections": m.get("sections")},
            default=str) + "\n")
        return failed
    if m and "sections" in m:
        _print_sections(name, m)
    dat = m.get("dat", {})
    for sec, d in dat.get("sections", {}).items():
        out.print(f"DAT {sec}: {d['status']}" + (f" ({d['reason']})" if "reason" in d else ""))
    if any(d["status"] != "written" for d in dat.get("sections", {}).values()):
        out.print(f"DAT: {dat.get('otherwise', '')}", highlight=False, soft_wrap=True)
    out.print(f"wrote {len(files)} files to {out_dir}" + (" (zip)" if as_zip else ""))
    return failed


def _speckle_server() -> tuple[str, str]:
    """The configured Speckle server and token, or exit 2 saying how to set them."""
    from service.store.settings import get_settings

    settings = get_settings()
    if not settings.speckle_url or not settings.speckle_token:
        fail("--speckle-project: set KNITSHELL_SPECKLE_URL (the server) and KNITSHELL_SPECKLE_TOKEN (a personal "
             "access token with streams:write) first")
    return settings.speckle_url, settings.speckle_token


def _send_speckle(server: tuple[str, str], serialized: str, project: str, model: str, name: str) -> None:
    from service.export.speckle import send_to_server

    try:
        sent = send_to_server(serialized, *server, project, model, message=f"knitshell {name}")
    except Exception as exc:  # the server's or the network's: said in a line
        fail(f"--speckle-project: could not send to {server[0]}: {type(exc).__name__}: {exc}")
    err.print(f"sent to Speckle: {sent.where}", highlight=False, soft_wrap=True)


def _formats(formats: str) -> tuple[set[str], bool]:
    """The export formats ``--format`` names (``all`` expanded) and whether to zip them."""
    from core.knit.export import FORMATS
    from service.export.bundle import ALL_FORMATS

    wanted = {f.strip() for f in formats.split(",") if f.strip()}
    as_zip = "zip" in wanted
    wanted.discard("zip")
    if not wanted or "all" in wanted:
        wanted = (wanted - {"all"}) | set(FORMATS)
    bad = wanted - set(ALL_FORMATS)
    if bad:
        fail(f"--format: unknown {', '.join(sorted(bad))}; formats: all, zip, {', '.join(ALL_FORMATS)}")
    return wanted, as_zip


def _print_sections(name: str, m: dict[str, Any]) -> None:
    """The manifest's knit sections as a table, then the totals."""
    table = Table(title=f"{name}: knit sections")
    for col in ("section", "needles", "courses", "pockets", "passes", "machine time h", "check"):
        table.add_column(col)
    validation = m.get("validation", {})
    checks = validation.get("programs", {})
    for s in m["sections"]:
        est = m["estimates"]["sections"][s["name"]]
        chk = checks.get(s["files"]["knitout"])
        verdict = "-" if chk is None else ("ok" if chk["ok"] else "FAILED") + (
            f" ({chk['warnings']['count']} warnings)" if chk and chk.get("warnings") else "")
        table.add_row(s["name"], str(s["needles"]), str(s["courses"]), str(s["pockets"]),
                      str(est["carriage_passes"]), f"{est['machine_time_h']:.1f}", verdict)
    out.print(table)
    tot = m["estimates"]["total"]
    basis = {"knitout": "", "model": ", passes by the simple model",
             "mixed": ", passes by the simple model where no program was generated"}[tot["carriage_passes_source"]]
    out.print(f"{len(m['pockets'])} pockets, {tot['stitches']:,} stitches, {tot['machine_time_h']:.1f} h "
              f"machine time (calibrated on the paper's ~30 h{basis}), yarn "
              f"{tot['yarn_g']['body'] / 1e3:.2f} kg body + {tot['yarn_g']['pocket'] / 1e3:.2f} kg pocket; "
              f"knitout check: {validation.get('status', 'not run')}")


def _design_of_shell(shell_id: int) -> Design:
    from sqlalchemy.orm import Session

    from service.store.shells import get_shell

    _, engine = database(migrate=False)
    with Session(engine) as session:
        found = get_shell(session, shell_id)
    if found is None or found["design"] is None:
        fail(f"--shell: no shell {shell_id} in the catalog")
    return design_from({"design": found["design"]})
