"""Crossing contact: the 1:20 study model's curvature by insertion order, and the
pavilion with contact on and off.

``python -m benchmarks.contact``

1. The study presets (8 units of 60 mm acrylic struts) evaluated with ``course_first`` and
   ``wale_first``, with and without contact. Reported per run: status, the curvatures along the wale
   and course axes (a quadric fitted to the strut ends, ``z = ... + k_w x^2 / 2 + k_c y^2 / 2``, and
   the chord and height the paper measured, ``8 h / (c^2 + 4 h^2)``) and the run time.
2. The same study from six starts (the centre lifted or lowered by 5, 10, 20 mm): whether the loose
   piece's equilibrium depends on where it starts, and whether any is stable.
3. The study at a 5 mm membrane resolution (the struts' lines mesh edges, the first strut's crossing
   a node of the knit, the second strut's its own), for the preset's layout and for the pavilion's
   spacing-to-span ratios (units 19 mm apart wale-wise, 17 mm course-wise: each strut reaching past
   its neighbours' ends), lifted and lowered 5 mm at the start. Reported besides: the potential
   energy, the smallest tangent eigenvalue and the share of slack knit.
4. The study on a table under its own weight (the presets ``study-1-20-table-*``: 5 mm, the
   pavilion's spacing, and the loose presets' spacing for comparison), on either face, from starts
   lifted 10 and 5 mm and lowered 5 mm, and the paper's test on the converged runs: along each axis,
   is the arc greater when the perpendicular strut goes in first?
5. ``pavilion-2019`` at the form stage with contact off and on: status, apex, lowest opening,
   largest strut compression and moment, largest contact force, run time.

Writes ``benchmarks/results/contact.json`` and the ``contact`` section of docs/benchmarks.md.
Nothing here is asserted: a run that does not converge is reported as such.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import publish, table
from core.engine.elements.contacts import contact_forces
from core.engine.elements.hinges import hinge_moments
from core.engine.tangent import energy_state
from core.shell.evaluation import evaluate
from core.shell.presets import preset

OUT = Path(__file__).resolve().parent / "results"


def curvatures(x: np.ndarray) -> dict[str, float]:
    """Curvatures (1/m) of the strut ends along x (wale-wise) and y (course-wise): a fitted quadric,
    and chord and height (the chord the extent along the axis, the height the quadric's sagitta)."""
    a = np.c_[np.ones(len(x)), x[:, 0], x[:, 1], x[:, 0] ** 2 / 2, x[:, 1] ** 2 / 2, x[:, 0] * x[:, 1]]
    coef = np.linalg.lstsq(a, x[:, 2], rcond=None)[0]
    out: dict[str, float] = {}
    for name, k, axis in (("wale", coef[3], 0), ("course", coef[4], 1)):
        chord = float(np.ptp(x[:, axis]))
        height = abs(float(k)) * chord**2 / 8
        out[f"k_{name}"] = float(k)
        out[f"chord_{name}"] = chord
        out[f"height_{name}"] = height
        out[f"arc_{name}"] = 8 * height / (chord**2 + 4 * height**2)
    return out


RECIPROCAL = {"row_spacing": 0.019, "column_spacing": 0.017}
"""The study's units at the pavilion's ratios of unit spacing to flat strut span (0.64 wale-wise,
0.55 course-wise; 60 mm struts at stretches 2.0 and 1.9)."""


SPACED = {"row_spacing": 0.04, "column_spacing": 0.03}
"""The loose study presets' spacing: units 40 and 30 mm apart, the struts not reaching their
neighbours."""


def _layout(r: dict[str, Any]) -> str:
    if r["preset"].startswith("study-1-20-table"):
        return "spaced" if "row_spacing" in r else "reciprocal"
    return "reciprocal" if "row_spacing" in r else "preset"


def _run(name: str, **update: Any) -> dict[str, Any]:
    design = preset(name).model_copy(update=update)
    design = type(design)(**design.model_dump())  # validated, as a job's would be
    t0 = time.perf_counter()
    ev = evaluate(design, compute="form")
    seconds = time.perf_counter() - t0
    r, model = ev.result, ev.model
    assert r is not None and model is not None
    net = model.network
    x = r.nodes
    moment = hinge_moments(x, net.hinges, net.hinge_stiffness) if len(net.hinges) else np.zeros(0)
    contact = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)[1] \
        if len(net.contacts) else np.zeros(0)
    strut = model.strut_forces(r.forces)
    slack = float(np.mean(r.forces[net.is_cable] <= 0.0)) if net.is_cable.any() else 0.0
    return {"preset": name, **{k: v for k, v in update.items() if isinstance(v, (bool, int, float, str))},
            "status": r.status.value, "message": r.message, "stable": r.stable, "seconds": seconds,
            "nodes": net.n_nodes,
            "energy": float(energy_state(net, x)[3]), "min_eigenvalue": r.min_stiffness_eigenvalue,
            "slack_share": slack,
            "apex": float(ev.metrics.get("apex_height") or 0.0),
            "min_opening": float(ev.metrics.get("min_opening_height") or 0.0),
            "max_compression": float(max(0.0, -strut.min())),
            "max_moment": float(moment.max(initial=0.0)), "max_contact": float(contact.max(initial=0.0)),
            **curvatures(x[:len(ev.pattern.ends)])}


def effect(runs: list[dict[str, Any]]) -> str:
    """The paper's test (Sec. 4.1) on the table runs: along each axis, is the curvature (chord and
    height) greater when the strut perpendicular to that axis goes in first? Per layout and face, from
    the runs that converged; each order's starts must agree to be counted as one form."""
    lines = []
    groups: dict[tuple[str, str], dict[str, list[dict[str, Any]]]] = {}
    for r in runs:
        if r["status"] != "converged":
            continue
        key = (_layout(r), r["table_face"])
        groups.setdefault(key, {}).setdefault(r["preset"].rsplit("-", 2)[-2] + "-first", []).append(r)
    for (layout, face), by_order in groups.items():
        cf, wf = by_order.get("course-first", []), by_order.get("wale-first", [])
        if not cf or not wf:
            lines.append(f"- {layout}, {face} down: an order has no converged run")
            continue
        if min(len(cf), len(wf)) > 1:
            spread = max(float(np.ptp([r[k] for r in rs])) for rs in (cf, wf) for k in ("arc_wale", "arc_course"))
            starts = f"starts agree to {spread:.1e} 1/m"
        else:
            starts = "one start converged for an order"
        c = {k: float(np.mean([r[k] for r in cf])) for k in ("arc_wale", "arc_course")}
        w = {k: float(np.mean([r[k] for r in wf])) for k in ("arc_wale", "arc_course")}
        wale_ok, course_ok = c["arc_wale"] > w["arc_wale"], w["arc_course"] > c["arc_course"]
        lines.append(
            f"- {layout}, {face} down ({starts}): wale axis {c['arc_wale']:.2f} course-first "
            f"against {w['arc_wale']:.2f} wale-first ({'paper' if wale_ok else 'NOT the paper'}'s direction, "
            f"{100 * (c['arc_wale'] / w['arc_wale'] - 1):+.0f} %); course axis {w['arc_course']:.2f} wale-first "
            f"against {c['arc_course']:.2f} course-first ({'paper' if course_ok else 'NOT the paper'}'s direction, "
            f"{100 * (w['arc_course'] / c['arc_course'] - 1):+.0f} %)")
    return "The paper's insertion-order effect on the table (arc curvature, 1/m):\n\n" + "\n".join(lines)


def _eig(value: float | None) -> str:
    return "-" if value is None else f"{value:.1e}"


def main() -> None:
    study = [_run(f"study-1-20-{order}", crossing_contact=contact)
             for order in ("course-first", "wale-first") for contact in (False, True)]
    starts = [_run(f"study-1-20-{order}", upward_bias=bias)
              for order in ("course-first", "wale-first") for bias in (0.005, -0.005, 0.01, -0.01, 0.02, -0.02)]
    fine = [_run(f"study-1-20-{order}", membrane_resolution=0.005, upward_bias=bias, **layout)
            for layout in ({}, RECIPROCAL) for order in ("course-first", "wale-first") for bias in (0.005, -0.005)]
    on_table = [_run(f"study-1-20-table-{order}", table_face=face, upward_bias=bias, **layout)
                for layout in ({}, SPACED) for face in ("membrane", "struts")
                for order in ("course-first", "wale-first") for bias in (0.01, 0.005, -0.005)]
    pavilion = [_run("pavilion-2019", crossing_contact=contact) for contact in (False, True)]
    OUT.mkdir(exist_ok=True)
    (OUT / "contact.json").write_text(json.dumps(
        {"study": study, "starts": starts, "fine": fine, "table": on_table, "pavilion": pavilion}, indent=1))
    rows = [[r["preset"][11:], r["crossing_contact"], r["status"], f"{r['k_wale']:.2f}", f"{r['k_course']:.2f}",
             f"{r['arc_wale']:.2f}", f"{r['arc_course']:.2f}", f"{r['max_contact']:.3f}", f"{r['seconds']:.2f}"]
            for r in study]
    body = "1:20 study (curvatures in 1/m; k from a quadric fit, arc from chord and height):\n\n" + table(
        ["order", "contact", "status", "k wale", "k course", "arc wale", "arc course", "max contact N", "s"], rows)
    rows = [[r["preset"][11:], f"{1e3 * r['upward_bias']:+.0f}", r["status"], r["stable"], f"{r['k_wale']:.2f}",
             f"{r['k_course']:.2f}"] for r in starts]
    body += "\n\nThe study with contact from six starts (centre lifted or lowered, mm):\n\n" + table(
        ["order", "start mm", "status", "stable", "k wale", "k course"], rows)
    rows = [["reciprocal" if "row_spacing" in r else "preset", r["preset"][11:], f"{1e3 * r['upward_bias']:+.0f}",
             r["nodes"], r["status"], _eig(r["min_eigenvalue"]),
             f"{100 * r['slack_share']:.0f} %",
             f"{r['energy']:.6f}", f"{r['k_wale']:.2f}", f"{r['k_course']:.2f}", f"{r['seconds']:.1f}"] for r in fine]
    body += "\n\nThe study at a 5 mm membrane resolution (the first strut's crossing a node of the knit):\n\n" + table(
        ["layout", "order", "start mm", "nodes", "status", "min eigenvalue N/m", "slack knit", "energy J",
         "k wale", "k course", "s"], rows)
    rows = [[_layout(r), r["table_face"], r["preset"][17:],
             f"{1e3 * r['upward_bias']:+.0f}", r["status"], _eig(r["min_eigenvalue"]), f"{r['energy']:.6f}",
             f"{r['k_wale']:.2f}", f"{r['k_course']:.2f}", f"{r['arc_wale']:.2f}", f"{r['arc_course']:.2f}",
             f"{r['seconds']:.1f}"] for r in on_table]
    body += ("\n\nThe study at 5 mm on a table under its own weight (form-found free, then laid on the face "
             "named):\n\n") + table(
        ["layout", "face down", "order", "start mm", "status", "min eigenvalue N/m", "energy J", "k wale",
         "k course", "arc wale", "arc course", "s"], rows)
    body += "\n\n" + effect(on_table)
    rows = [[r["crossing_contact"], r["status"], f"{r['apex']:.3f}", f"{r['min_opening']:.2f}",
             f"{r['max_compression']:.1f}", f"{r['max_moment']:.2f}", f"{r['max_contact']:.1f}", f"{r['seconds']:.2f}"]
            for r in pavilion]
    body += "\n\n`pavilion-2019`, form stage:\n\n" + table(
        ["contact", "status", "apex m", "lowest opening m", "max compression N", "max moment N m",
         "max contact N", "s"], rows)
    print(body)
    publish("contact", "python -m benchmarks.contact", body)


if __name__ == "__main__":
    main()
