"""What each load path changes on the pavilion as built, one at a time and together: its footings, bases, knit
and tubes.

``python -m benchmarks.footings [--only LABEL ...]``

Every row is the whole evaluation with the structure stage (``evaluate(..., compute="structure")``): the
gravity path from the weightless form (its first limit point, whether it stands under its whole weight), the
form (apex, lowest opening), the four load cases (how many stand), the load factor, the worst utilizations
over the standing cases (struts, knit, pockets, footings: the sockets' moments and the bases' lift, sliding
and tipping), the largest displacement, the verdict, and the seconds it took. The rows start from the preset
``pavilion-2019`` (sockets in 10 kg bases): pins instead (the 0.13.0 model), then one change at a time (a
clamp, heavier bases, a stiffer knit, a larger tube), then all of them together: what it would take for the
pavilion to stand sound in this model, measured.

Writes ``benchmarks/results/footings.json``, ``benchmarks/results/footings.png`` and the ``footings``
section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import publish, table
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.shell.materials import KnitMaterial, j_curve
from core.shell.presets import PRESETS

OUT = Path(__file__).resolve().parent / "results"
STIFF_KNIT = 4.0
"""Knit stiffness multiple of the 'stiffer knit' row (the default: 200 / 100 N/m at 100 %, wale / course)."""
HEAVY_BASE = 40.0
"""kg of each base in the 'heavier bases' row (the preset's: 10)."""
TUBE = {"outer_diameter": 0.02, "wall": 0.0015}
"""The 'larger tube' row: a 20 mm x 1.5 mm carbon tube (the paper's: 14 mm x 1 mm, assumed wall)."""


def _stiff_knit(factor: float) -> dict[str, Any]:
    wale, course = j_curve(200.0 * factor), j_curve(100.0 * factor)
    return KnitMaterial(wale=wale, course=course, strength_wale=3960.0, strength_course=1980.0).model_dump()


def rows() -> list[tuple[str, dict[str, Any]]]:
    base = dict(PRESETS["pavilion-2019"])
    socket = dict(base["footing"])
    together = {**base, "footing": {**socket, "kind": "clamp", "base_mass": HEAVY_BASE},
                "knit": _stiff_knit(STIFF_KNIT), "strut_section": TUBE}
    return [
        ("pins (the 0.13.0 model)", {**base, "footing": {"kind": "pin"}}),
        ("sockets in 10 kg bases (the preset, as built)", base),
        ("clamps (a seat that does not give)", {**base, "footing": {**socket, "kind": "clamp"}}),
        (f"sockets in {HEAVY_BASE:g} kg bases", {**base, "footing": {**socket, "base_mass": HEAVY_BASE}}),
        (f"sockets, knit {STIFF_KNIT:g}x stiffer", {**base, "knit": _stiff_knit(STIFF_KNIT)}),
        ("sockets, 20 x 1.5 mm tubes", {**base, "strut_section": TUBE}),
        ("all together: clamps, heavier bases, stiffer knit, larger tubes", together),
        ("sockets, crossings bearing and stuck (0.18.0)", {**base, "crossing_contact": True}),
        ("sockets, crossings bearing, frictionless (0.18.0)",
         {**base, "crossing_contact": True, "crossing_friction": "none"}),
    ]


def measure(values: dict[str, Any]) -> dict[str, Any]:
    t0 = time.perf_counter()
    ev = evaluate(Design(**values), compute=Compute.STRUCTURE)
    seconds = time.perf_counter() - t0
    m = ev.metrics
    out: dict[str, Any] = {k: m.get(k) for k in (
        "status", "apex_height", "min_opening_height", "standing_load", "snap_through_load", "on_floor", "load_factor",
        "max_strut_utilization", "max_membrane_utilization", "max_pocket_utilization", "max_footing_utilization",
        "max_socket_utilization", "max_lift_utilization", "max_slide_utilization", "max_tip_utilization",
        "max_socket_moment", "max_displacement", "structurally_sound", "feasible", "dead_load",
        "max_contact_force", "max_friction_utilization")}
    cases = m.get("load_cases") or {}
    out["cases_standing"] = sum(bool(c["stands"]) for c in cases.values())
    out["cases"] = len(cases)
    out["snaps"] = len((ev.result.extra.get("snaps") or []) if ev.result is not None else [])
    out["reasons"] = list(ev.reasons)
    out["seconds"] = seconds
    return out


def _fmt(value: Any, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def _plot(found: list[tuple[str, dict[str, Any]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [("max_strut_utilization", "struts"), ("max_membrane_utilization", "knit"),
            ("max_pocket_utilization", "pockets"), ("max_footing_utilization", "footings")]
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 4.8))
    y = np.arange(len(found))
    width = 0.2
    for k, (key, label) in enumerate(keys):
        values = [min(r[key], 20.0) if r[key] is not None else 0.0 for _, r in found]
        a.barh(y + (k - 1.5) * width, values, height=width, label=label)
    a.axvline(1.0, color="k", lw=0.8)
    a.set_xscale("symlog", linthresh=1.0)
    a.set_yticks(y, [label for label, _ in found], fontsize=7)
    a.invert_yaxis()
    a.set_xlabel("worst utilization, standing cases (capped at 20)")
    a.legend(fontsize=7)
    b.barh(y, [r["apex_height"] or 0.0 for _, r in found],
           color=["tab:green" if r["structurally_sound"] else "tab:orange" if r["standing_load"] == 1.0 else "tab:red"
                  for _, r in found])
    b.axvspan(2.7, 3.3, color="0.85", zorder=0)
    b.set_yticks(y, [""] * len(found))
    b.invert_yaxis()
    b.set_xlabel("apex, m (grey: the built 2.7-3.3 m)")
    fig.suptitle("the pavilion as built: what each load path changes (apex: green sound, orange stands under its "
                 "weight, red collapses)")
    fig.tight_layout()
    fig.savefig(OUT / "footings.png", dpi=120)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None, help="run only the rows whose label starts with one of these")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    found = []
    for label, values in rows():
        if args.only and not any(label.startswith(p) for p in args.only):
            continue
        print(f"  {label} ...", flush=True)
        r = measure(values)
        print(f"    {r['seconds']:.0f} s: apex {_fmt(r['apex_height'])} m, stands to {_fmt(r['standing_load'])} G, "
              f"sound {r['structurally_sound']}", flush=True)
        found.append((label, r))
    if args.only and (OUT / "footings.json").exists():  # the other rows as the last full run measured them
        kept = dict(json.loads((OUT / "footings.json").read_text()))
        kept.update(dict(found))
        found = [(label, kept[label]) for label, _ in rows() if label in kept]
    head = ["pavilion", "first limit x G", "limit points", "stands under 1 G", "apex m", "lowest opening m",
            "cases standing", "load factor", "struts", "knit", "pockets", "sockets", "lift", "slide", "tip",
            "largest displacement m", "sound", "s"]
    body_rows = [[label, _fmt(r["snap_through_load"], ".3f"), str(r["snaps"]),
                  "yes" if r["standing_load"] == 1.0 and not r["on_floor"]
                  else f"no ({_fmt(r['standing_load'], '.3f')})",
                  _fmt(r["apex_height"]), _fmt(r["min_opening_height"]), f"{r['cases_standing']} / 4",
                  _fmt(r["load_factor"]), _fmt(r["max_strut_utilization"]), _fmt(r["max_membrane_utilization"]),
                  _fmt(r["max_pocket_utilization"]), _fmt(r["max_socket_utilization"]), _fmt(r["max_lift_utilization"]),
                  _fmt(r["max_slide_utilization"]), _fmt(r["max_tip_utilization"]), _fmt(r["max_displacement"]),
                  "yes" if r["structurally_sound"] else "no", f"{r['seconds']:.0f}"] for label, r in found]
    print(table(head, body_rows))
    _plot(found)
    (OUT / "footings.json").write_text(json.dumps(found, indent=1, default=str))
    body = ("The pavilion as built (the preset: sockets in 10 kg bases) with one load path changed at a time, then "
            "all together; every row the whole evaluation with its load cases (utilizations: the worst over the "
            "standing cases, '-' when none stands or the check does not apply):\n\n" + table(head, body_rows))
    if len(found) < len(rows()):  # a partial run: docs/benchmarks.md keeps the last whole table
        print(f"docs/benchmarks.md not updated: {len(found)} of {len(rows())} rows measured (run them all to publish)")
        return
    publish("footings", "python -m benchmarks.footings", body)


if __name__ == "__main__":
    main()
