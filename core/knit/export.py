"""The export bundle of a shell: knit files, manifest, assembly documents, geometry, as bytes.

``export_files(design, formats)`` computes only what the formats need: the knit files and the
cut list need the flat pattern alone; footings, the plan's feet heights and geometry need the
form-found shell (``evaluation`` is computed when not given and one of those is asked for).
Files are named ``<section>.k``, ``<section>-stitchmap.png``, ``manifest.json``, ``struts.csv``,
``footings.csv``, ``insertion-order.csv``, ``assembly.png``, ``shell.obj``, ``shell.glb``,
``shell.3dm``, ``shell.compas.json`` (COMPAS data) and ``shell.speckle.json`` (a serialized Speckle object).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from core.knit.assembly import (
    AssemblyOptions,
    assembly_png,
    footings_csv,
    insertion_order_csv,
    strut_records,
    struts_csv,
)
from core.knit.bridges import compas_json, speckle_collection
from core.knit.geometry import glb_bytes, obj_text, rhino_3dm_bytes
from core.knit.knitout import YARNS, KnitoutProgram, knitout
from core.knit.plan import LEGEND, KnitPlan, KnitPlanError, knit_plan
from core.knit.stitchmap import stitchmap_png
from core.shell.design import Design
from core.shell.evaluation import Compute, Evaluation, evaluate
from core.shell.pattern import StrutPattern, strut_pattern
from core.versions import SOLVER_VERSION

__all__ = ["FORMATS", "GEOMETRY", "NEEDS_FORM", "export_files", "knitout_for_bed", "manifest", "strut_table"]

FORMATS = ("knitout", "stitchmap", "manifest", "assembly", "obj", "glb", "3dm", "compas", "speckle")
GEOMETRY = frozenset({"obj", "glb", "3dm", "compas", "speckle"})
"""The formats of the form-found shell for designers' tools (``geometry``, ``bridges``)."""
NEEDS_FORM = {"assembly", *GEOMETRY}


def manifest(design: Design, plan: KnitPlan, programs: dict[str, KnitoutProgram] | None = None,
             validation: dict[str, Any] | None = None, name: str = "") -> dict[str, Any]:
    m = plan.machine
    passes = {k: p.passes for k, p in programs.items()} if programs else None
    sections = []
    for s in plan.sections:
        sec: dict[str, Any] = {
            "name": s.name, "petal": s.petal + 1, "band": s.band + 1, "strip": s.strip + 1,
            "needles": s.width, "courses": s.height,
            "width_mm": round(s.width * m.wale_width * 1e3, 1), "length_mm": round(s.height * m.course_height * 1e3, 1),
            "petal_courses": list(s.courses), "petal_needles": list(s.needles),
            "carriers": {str(c): y for c, y in sorted(s.carriers.items())},
            "pockets": len(s.pockets), "stitches": s.counts(),
            "files": {"knitout": f"{s.name}.k", "stitchmap": f"{s.name}-stitchmap.png"},
        }
        if programs and s.name in programs:
            p = programs[s.name]
            sec["knitout"] = {"instructions": p.instructions, "carriage_passes": p.passes, "tubes": p.tubes,
                              "bed_needles": [p.needle_offset, p.needle_offset + s.width - 1]}
        sections.append(sec)
    return {
        "knitshell": {"name": name, "solver_version": SOLVER_VERSION, "design_version": design.design_version},
        "profile": {**m.model_dump(mode="json"), "needle_pitch": m.needle_pitch, "shrinkage": m.shrinkage,
                    "usable_needles": m.usable_needles,
                    "machine": f"Shima Seiki MACH2XS {m.gauge}G, {m.needle_count} needles a bed"},
        "stitch_map": {"pixel": "one body stitch",
                       "legend": {str(k): v for k, v in {**LEGEND, **{z.code: z.label for z in plan.zones}}.items()},
                       "course_0": "bottom row, knitted first, at the hub end of the petal"},
        "yarns": {**YARNS, **{z.key: z.label for z in plan.zones}},
        "sections": sections,
        "pockets": [{"strut_end": p.end, "strut": p.strut, "kind": p.kind, "petal": p.petal + 1,
                     "section": p.section, "carrier": p.carrier, "centre_course_needle": list(p.centre),
                     "courses": list(p.courses), "needles": list(p.needles)} for p in plan.pockets],
        "seams": [{"a": s.a, "a_edge": s.a_edge, "b": s.b, "b_edge": s.b_edge, "length_m": round(s.length, 4),
                   "kind": s.kind} for s in plan.seams],
        "estimates": plan.estimates(passes),
        "notes": plan.notes,
        "validation": validation or {"status": "not run"},
    }


def export_files(design: Design, formats: set[str] | None = None, *, evaluation: Evaluation | None = None,
                 sections: set[str] | None = None, name: str = "shell",
                 assembly: AssemblyOptions = AssemblyOptions(),
                 on_step: Callable[[str], None] | None = None) -> tuple[dict[str, bytes], dict[str, Any]]:
    """(files, manifest) for the requested formats (all when None). Raises ``KnitPlanError``.
    ``on_step(label)`` is called after each piece of work (the plan, each section, the form, the
    assembly documents, the geometry): a caller's progress report, which may raise to stop."""
    step = on_step or (lambda _label: None)
    formats = set(FORMATS) if formats is None else set(formats)
    unknown = formats - set(FORMATS)
    if unknown:
        raise ValueError(f"format: unknown {sorted(unknown)}; formats: {', '.join(FORMATS)}")
    pattern: StrutPattern = evaluation.pattern if evaluation is not None else strut_pattern(design)
    if formats & NEEDS_FORM and (evaluation is None or evaluation.result is None):
        evaluation = evaluate(design, compute=Compute.FORM)
        step("form-found the shell")
    files: dict[str, bytes] = {}
    info: dict[str, Any] = {}
    plan: KnitPlan | None = None
    if formats & {"knitout", "stitchmap", "manifest"}:
        plan = knit_plan(pattern, design)
        step("planned the knit")
        programs = _knit_files(plan, design, formats, sections, name, files, step)
        info = manifest(design, plan, programs, name=name)
    if "assembly" in formats:
        assert evaluation is not None and evaluation.result is not None
        files["struts.csv"] = struts_csv(pattern, assembly).encode()
        files["footings.csv"] = footings_csv(pattern, evaluation.result.nodes).encode()
        files["insertion-order.csv"] = insertion_order_csv(pattern, design.first_kind).encode()
        files["assembly.png"] = assembly_png(pattern, title=f"{name}: insertion order", first_kind=design.first_kind)
        step("wrote the assembly documents")
    if formats & GEOMETRY:
        assert evaluation is not None
        files.update(_geometry_files(evaluation, formats, name, plan))
        step("wrote the geometry")
    if info:
        info["form"] = form_summary(evaluation)
    if "manifest" in formats:
        files["manifest.json"] = json.dumps(info, indent=1).encode()
    return files, info


def form_summary(evaluation: Evaluation | None) -> dict[str, Any]:
    """The manifest's account of the form the geometry and assembly files come from: its membrane
    resolution level, node count, solve status and each metric's discretization error estimate."""
    if evaluation is None or evaluation.result is None:
        return {"computed": False, "why": "no file of this export needs the form (the knit programs follow "
                                          "the flat pattern)"}
    m = evaluation.metrics
    return {"computed": True, "status": m.get("status"), "membrane_resolution": m.get("membrane_resolution"),
            "level": "level 0: the cable net on the strut ends" if m.get("membrane_resolution") is None
            else f"quality mesh of {m['membrane_resolution']:g} m edges",
            "membrane_nodes": m.get("membrane_nodes"), "apex_height": m.get("apex_height"),
            "errors": {k[:-6]: v for k, v in m.items() if k.endswith("_error") and v is not None},
            "resolution_orders": m.get("resolution_orders", {}),
            "error_estimate": "Richardson extrapolation from the three finest levels (two: their difference)"
            if m.get("membrane_resolution") is not None else "none: level 0 is not refined"}


def _knit_files(plan: KnitPlan, design: Design, formats: set[str], sections: set[str] | None, name: str,
                files: dict[str, bytes], step: Callable[[str], None]) -> dict[str, KnitoutProgram]:
    """Knitout programs (kept for the manifest) and stitch maps of the wanted sections, into ``files``."""
    wanted = [s for s in plan.sections if sections is None or s.name in sections]
    if sections is not None and not wanted:
        raise ValueError(f"section: none of {sorted(sections)}; sections: "
                         f"{', '.join(s.name for s in plan.sections)}")
    programs: dict[str, KnitoutProgram] = {}
    for s in wanted:
        if "knitout" in formats or "manifest" in formats:
            programs[s.name] = knitout(s, design.machine, title=name)
            if "knitout" in formats:
                files[f"{s.name}.k"] = programs[s.name].text.encode()
        if "stitchmap" in formats:
            files[f"{s.name}-stitchmap.png"] = stitchmap_png(s)
        step(f"wrote section {s.name}")
    return programs


def strut_table(evaluation: Evaluation, plan: KnitPlan | None = None) -> list[dict[str, Any]]:
    """Each strut's record (``core.knit.assembly.strut_records``) from an evaluation: its force in the form when
    one was found, its utilization over the load cases that stand, its sections from ``plan`` when given."""
    forces = utilization = None
    if evaluation.result is not None and evaluation.model is not None:
        forces = evaluation.model.strut_forces(evaluation.result.forces)
    structure = evaluation.structure
    standing = [c.strut_utilization for c in structure.cases if c.stands] if structure is not None else []
    if standing:
        utilization = np.max(standing, axis=0)
    sections = [(p.strut, p.section) for p in plan.pockets] if plan is not None else None
    return strut_records(evaluation.pattern, forces, utilization, sections,
                         sketch=evaluation.design.membrane_model == "linear")


def _geometry_files(evaluation: Evaluation, formats: set[str], name: str,
                    plan: KnitPlan | None = None) -> dict[str, bytes]:
    """The form-found shell as OBJ, glb and 3dm, as asked for (the 3dm's struts named and labelled: their
    knit sections from ``plan``, else from a plan made here when the shell can be knitted)."""
    assert evaluation.result is not None and evaluation.cable_net is not None and evaluation.model is not None
    x = evaluation.result.nodes[:evaluation.model.n_body]
    n_struts = evaluation.pattern.n_struts
    struts = np.c_[np.arange(0, 2 * n_struts, 2), np.arange(1, 2 * n_struts, 2)]
    cables, tri = evaluation.cable_net.edges, evaluation.cable_net.triangles
    files = {}
    if "obj" in formats:
        files["shell.obj"] = obj_text(x, struts, cables, tri, name=name).encode()
    if "glb" in formats:
        files["shell.glb"] = glb_bytes(x, struts, cables, tri)
    if formats & {"3dm", "compas", "speckle"}:
        if plan is None:
            try:
                plan = knit_plan(evaluation.pattern, evaluation.design)
            except KnitPlanError:
                plan = None  # the struts are labelled without their sections
        table = strut_table(evaluation, plan)
        header = {"name": name, "solver_version": SOLVER_VERSION, "verdict": evaluation.verdict_text(),
                  "apex_height_m": evaluation.metrics.get("apex_height"),
                  "design": evaluation.design.model_dump_json()}
        if "3dm" in formats:
            document = {f"knitshell.{k}": str(v) for k, v in header.items()}
            files["shell.3dm"] = rhino_3dm_bytes(x, struts, cables, tri, table, document)
        if "compas" in formats:
            edges, member_forces, rest = evaluation.model.drawn_members(evaluation.result.forces)
            files["shell.compas.json"] = compas_json(x, edges[:n_struts], edges[n_struts:], tri,
                                                     evaluation.pattern.feet, table, member_forces, rest,
                                                     header).encode()
        if "speckle" in formats:
            import warnings

            from specklepy.api import operations

            collection = speckle_collection(name, x, struts, cables, tri, table, header)
            with warnings.catch_warnings():
                # specklepy 2026.9 deprecates its JSON objects for a server-side Parquet bundle pipeline; the
                # JSON objects are what a file, a local transport and today's servers take
                warnings.simplefilter("ignore", DeprecationWarning)
                files["shell.speckle.json"] = operations.serialize(collection).encode()
    return files


def knitout_for_bed(design: Design, bed: int, sections: set[str] | None = None,
                    name: str = "shell") -> dict[str, KnitoutProgram | str]:
    """Each section's program centred on a bed of ``bed`` needles (for converters that assume
    one), or the reason it does not fit."""
    plan = knit_plan(strut_pattern(design), design)
    out: dict[str, KnitoutProgram | str] = {}
    for s in plan.sections:
        if sections is not None and s.name not in sections:
            continue
        try:
            out[s.name] = knitout(s, design.machine, title=name, bed=bed)
        except ValueError as exc:
            out[s.name] = str(exc)
    return out
