"""What each piece of physics changes on the pavilion, and whether any physical setting stands.

``python -m benchmarks.physics [--n 40] [--seed 1]``

1. The membrane as knitted, one piece at a time and together, against the bar net of 0.12.0 (knit
   strips by tributary width, the knit weighed at 0.19 kg/m^2 of level 0's area, found from the flat
   start under its whole weight): the triangle membrane (the hub's darts left open), the sewn hub, the
   dead load of the knit plan and the struts, the gravity path from the weightless form; then all of
   them (the physical default) and the same at the 0.3 m resolution level (for the knit tension's
   discretization error). Each row: apex, lowest opening, the gravity path's standing and snap-through
   loads as multiples of the weight, the struts' largest utilization in the form (the structure
   stage's definition: compression over min(Euler with the sleeve's knock-down, crushing) / gamma_strut;
   only from a form that stands), the largest knit tension and its error, and the seconds an evaluation
   took, with its ratio to the bar net's in the same run. A piece is switched off by replacing one
   function for the row (the sewn rest shape, the dead load, the path).
   All on pinned feet, as 0.13.0 measured them: the footings' rows are ``benchmarks.footings``.
2. The earlier ablation of the bar net (abstract springs to the physical default) and a seeded Sobol
   search over the physical knobs (knit stiffness and stiffening, anisotropy, foot radius, stretches):
   the best standing shells, to say measured whether any stands tall with its struts below their
   buckling load.

Writes ``benchmarks/results/physics.json``, ``benchmarks/results/physics.png`` and the ``physics``
section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import core.shell.forms as forms
import core.shell.model as model_module
from benchmarks.report import publish, table
from core.explore.sampling import sample
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.shell.materials import KnitMaterial, j_curve
from core.shell.model import triangle_areas
from core.shell.pattern import strut_pattern
from core.shell.presets import PRESETS

OUT = Path(__file__).resolve().parent / "results"
OLD_AREAL_MASS = 0.19
"""kg/m^2: 0.12.0's knit weight, applied to level 0's triangulated area."""


def _knit(secant: float, linear_share: float, anisotropy: float) -> KnitMaterial:
    """A J-curve knit whose strengths are its curves' tensions at the yarn's 300 % (the rule of the materials)
    and whose shear rigidity the curves can carry."""
    wale, course = j_curve(secant, linear_share), j_curve(secant / anisotropy, linear_share)
    slope = min(float(np.min(np.diff(c.tension) / np.diff(c.strain))) for c in (wale, course))
    return KnitMaterial(wale=wale, course=course, strength_wale=float(wale.at(3.0)),
                        strength_course=float(course.at(3.0)), shear_rigidity=min(10.0, 0.5 * slope))


@contextlib.contextmanager
def _pieces(*, sewn: bool = True, dead: bool = True, path: bool = True) -> Iterator[None]:
    """Switch pieces of the membrane model off for one row by replacing the function that makes each."""
    keep = (model_module.sewn_rest, model_module.dead_load, forms.along_gravity)
    if not sewn:
        model_module.sewn_rest = lambda pattern, xy, tri: xy[tri]  # type: ignore[assignment]
    if not dead:
        true_dead = keep[1]

        def old_dead(pattern, design):  # type: ignore[no-untyped-def]
            level0 = cable_net(pattern, design, resolution=None)
            knit = OLD_AREAL_MASS * float(triangle_areas(level0.nodes, level0.triangles).sum())
            parts = true_dead(pattern, design)
            return replace(parts, end_caps=0.0, body_yarn=knit, pocket_yarn=0.0)

        model_module.dead_load = old_dead  # type: ignore[assignment]
    if not path:
        model_module_solve = forms.solve

        def flat_start(model, opts):  # type: ignore[no-untyped-def]
            return forms.checked(model_module_solve(model.network, options=opts), "form-finding")

        forms.along_gravity = flat_start  # type: ignore[assignment]
    try:
        yield
    finally:
        model_module.sewn_rest, model_module.dead_load, forms.along_gravity = keep  # type: ignore[assignment]


def _row(values: dict[str, Any], **pieces: bool) -> dict[str, Any]:
    design = Design(**values)
    if not pieces.get("dead", True) or values.get("membrane_element") == "bars":  # 0.12.0 had no end caps
        design = Design(**{**design.model_dump(), "strut_section": {**design.strut_section.model_dump(),
                                                                     "end_cap_mass": 0.0}})
    with _pieces(**pieces):
        t0 = time.perf_counter()
        ev = evaluate(design, compute=Compute.FORM)
        seconds = time.perf_counter() - t0
    m = ev.metrics
    out: dict[str, Any] = {k: m.get(k) for k in (
        "status", "apex_height", "min_opening_height", "standing_load", "snap_through_load", "max_knit_tension",
        "max_knit_tension_error", "dead_load", "on_floor", "membrane_nodes")}
    out["seconds"] = seconds
    assert ev.result is not None and ev.model is not None
    stands = ev.result.converged and bool(ev.result.stable) and m.get("standing_load", 1.0) == 1.0 \
        and not m.get("on_floor")
    s = ev.model.n_struts
    comp = np.maximum(-ev.model.strut_forces(ev.result.forces), 0.0)
    section, safety = design.strut_section, design.safety
    capacity = np.minimum(section.euler_load(strut_pattern(design).physical_length), section.crushing_load) \
        / safety.strut
    out["max_strut_utilization"] = float((comp[:s] / capacity).max()) if stands else None
    out["stands"] = stands
    return out


PINNED = {**PRESETS["pavilion-2019"], "footing": {"kind": "pin"}}
"""The pavilion on pins, as 0.13.0 measured it (the footings are benchmarks.footings')."""


def membrane_rows() -> list[tuple[str, dict[str, Any]]]:
    base = dict(PINNED)
    bars = {**base, "membrane_element": "bars"}
    tri = {**base, "membrane_element": "triangles"}
    old = dict(dead=False, path=False)
    steps: list[tuple[str, dict[str, Any], dict[str, bool]]] = [
        ("0.12.0: bar net, 0.19 kg/m^2 knit, flat start", bars, {"path": False}),
        ("bar net + the gravity path alone", bars, {}),
        ("triangles alone (darts open, 0.19 kg/m^2, flat start)", tri, {**old, "sewn": False}),
        ("triangles + the hub sewn", tri, {**old}),
        ("triangles + the dead load alone (darts open, flat start)", tri, {"path": False, "sewn": False}),
        ("triangles + the path alone (darts open, 0.19 kg/m^2)", tri, {"dead": False, "sewn": False}),
        ("all together (the 0.13.0 default, on pins)", tri, {}),
        ("all together, weightless (the path's start)", {**tri, "self_weight": False}, {}),
        ("bar net, weightless", {**bars, "self_weight": False}, {}),
        ("all together at the 0.3 m level", {**tri, "membrane_resolution": 0.3}, {}),
    ]
    out = []
    for label, values, pieces in steps:
        row = _row(values, **pieces)
        print(f"  {label}: {row['seconds']:.1f} s, apex {row['apex_height']:.2f} m", flush=True)
        out.append((label, row))
    return out


def _fmt(value: Any, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def ablation() -> list[tuple[str, dict[str, Any]]]:
    """The bar net from the abstract springs to the physical default (its knit strips, flat start)."""
    base = {**PINNED, "membrane_element": "bars"}
    steps = [
        ("abstract springs (cable_ea 1e5 N, strut_ea 2e6 N), no weight",
         {**base, "membrane_model": "linear", "self_weight": False}),
        ("+ self-weight of the linear model (0.12 kg/m, 0.35 kg/m^2)",
         {**base, "membrane_model": "linear", "self_weight": True}),
        ("carbon struts + linear isotropic knit (200 N/m at 100 %) by tributary width, no weight",
         {**base, "knit": _knit(200.0, 1.0, 1.0), "self_weight": False}),
        ("+ J-curve (tangent 2.4x the secant at 100 %)",
         {**base, "knit": _knit(200.0, 0.3, 1.0), "self_weight": False}),
        ("+ anisotropy (course-wise half as stiff)", {**base, "knit": _knit(200.0, 0.3, 2.0), "self_weight": False}),
        ("+ self-weight from the materials, along the gravity path", {**base, "knit": _knit(200.0, 0.3, 2.0)}),
    ]
    return [(label, _row(values)) for label, values in steps]


KNOBS = {
    "secant": (50.0, 5000.0),  # N/m at 100 %, log-uniform
    "linear_share": (0.05, 1.0),
    "anisotropy": (1.0, 4.0),
    "footprint_contraction": (0.45, 0.9),
    "course_stretch": (1.7, 2.4),
    "wale_stretch": (1.9, 2.4),
}


def search(n: int, seed: int) -> list[dict[str, Any]]:
    unit = {k: (0.0, 1.0) if k == "secant" else bounds for k, bounds in KNOBS.items()}
    rows = []
    for v in sample(unit, method="sobol", n=n, seed=seed):
        lo, hi = KNOBS["secant"]
        v["secant"] = float(np.exp(np.log(lo) + v["secant"] * (np.log(hi) - np.log(lo))))
        values = {**PINNED, "knit": _knit(v["secant"], v["linear_share"], v["anisotropy"]),
                  "footprint_contraction": v["footprint_contraction"], "course_stretch": v["course_stretch"],
                  "wale_stretch": v["wale_stretch"]}
        try:
            m = _row(values)
        except ValueError as exc:  # a layout the stretches make invalid
            m = {"status": f"invalid: {exc}".splitlines()[0][:80]}
        rows.append({**v, **m})
    return rows


def _plot(rows: list[tuple[str, dict[str, Any]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = [label for label, _ in rows]
    y = np.arange(len(rows))
    a.barh(y, [r["apex_height"] for _, r in rows], color=["tab:green" if r["stands"] else "tab:red" for _, r in rows])
    a.set_yticks(y, labels, fontsize=7)
    a.invert_yaxis()
    a.set_xlabel("apex height, m (green: stands under its whole weight)")
    b.barh(y, [r["seconds"] for _, r in rows], color="tab:blue")
    b.set_yticks(y, [""] * len(rows))
    b.invert_yaxis()
    b.set_xlabel("seconds per evaluation (this run)")
    fig.suptitle("the pavilion, piece by piece: the membrane as knitted")
    fig.tight_layout()
    fig.savefig(OUT / "physics.png", dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="Sobol points of the search (0: none)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    pieces = membrane_rows()
    base_s = pieces[0][1]["seconds"]
    mhead = ["model", "status", "apex m", "lowest opening m", "stands to x G", "snaps at x G", "strut utilization",
             "knit tension N/m", "its error N/m", "weight N", "nodes on the floor", "s", "s / bar net"]
    mrows = [[label, r["status"], _fmt(r["apex_height"]), _fmt(r["min_opening_height"]),
              _fmt(r["standing_load"], ".3f"), _fmt(r["snap_through_load"], ".3f"), _fmt(r["max_strut_utilization"]),
              _fmt(r["max_knit_tension"], ".0f"), _fmt(r["max_knit_tension_error"], ".0f"), _fmt(r["dead_load"], ".1f"),
              _fmt(r["on_floor"], "d"), f"{r['seconds']:.1f}", f"{r['seconds'] / base_s:.1f}"] for label, r in pieces]
    print(table(mhead, mrows))
    _plot(pieces)
    steps = ablation()
    rows = [[label, m["status"], _fmt(m["apex_height"]), _fmt(m["min_opening_height"]),
             _fmt(m["snap_through_load"], ".3f"), _fmt(m["max_strut_utilization"])] for label, m in steps]
    head = ["bar net", "status", "apex m", "lowest opening m", "snaps at x G", "strut utilization"]
    print(table(head, rows))
    found = search(args.n, args.seed) if args.n else []
    ok = [r for r in found if r.get("status") == "converged"]
    standing = [r for r in ok if r.get("stands") and r["apex_height"] >= 2.7]
    safe = [r for r in standing if (r["max_strut_utilization"] or 0.0) <= 1.0]
    best = sorted(ok, key=lambda r: (-bool(r.get("stands")), -r["apex_height"]))[:8]
    srows = [[f"{r['secant']:.0f}", f"{r['linear_share']:.2f}", f"{r['anisotropy']:.2f}",
              f"{r['footprint_contraction']:.2f}", f"{r['course_stretch']:.2f}", f"{r['wale_stretch']:.2f}",
              _fmt(r["apex_height"]), _fmt(r["min_opening_height"]), _fmt(r["snap_through_load"], ".3f"),
              _fmt(r["max_strut_utilization"])] for r in best]
    shead = ["knit N/m at 100 %", "linear share", "anisotropy", "foot contraction", "course stretch",
             "wale stretch", "apex m", "lowest opening m", "snaps at x G", "strut utilization"]
    summary = (f"{len(found)} Sobol points (seed {args.seed}): {len(ok)} converged, {len(standing)} stand "
               f"at least 2.7 m high under their whole weight, {len(safe)} of those with every strut's utilization "
               f"at most 1.")
    if found:
        print(table(shead, srows))
        print(summary)
    (OUT / "physics.json").write_text(json.dumps({"membrane": pieces, "ablation": steps, "search": found},
                                                 indent=1, default=str))
    body = ("The membrane as knitted, one piece at a time and together (triangles with wrinkling, the hub's "
            "darts sewn, the knit plan's dead load, the gravity path), against the bar net of 0.12.0 in the "
            "same run ('stands to' and 'snaps at': the gravity path's multiples of the weight; strut "
            "utilization only from a form that stands):\n\n" + table(mhead, mrows)
            + "\n\nThe bar net from the abstract springs to the physical materials:\n\n" + table(head, rows))
    if found:
        body += ("\n\nThe physical knobs searched (the triangle membrane), standing first, then by height:\n\n"
                 + table(shead, srows) + "\n\n" + summary)
    publish("physics", f"python -m benchmarks.physics --n {args.n} --seed {args.seed}", body)


if __name__ == "__main__":
    main()
