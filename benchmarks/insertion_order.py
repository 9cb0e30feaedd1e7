"""The insertion-order study measured as the paper measured it (Sec. 4.1, Fig. 10): each 1:20 piece lying on its
table, seen from the side along its wale-wise and course-wise axes, its chord and height with their signs, and
the chord-and-height curvature 8 h / (c^2 + 4 h^2) (``core.shell.metrics.side_view``).

    python -m benchmarks.insertion_order [--processes 2]

Both orders (``study-1-20-table-course-first``, ``-wale-first``), each from its own start (the preset's upward
bias) and from a lifted and a lowered one, on each face (the knit down, the struts down) and at two membrane
resolutions (the preset's 5 mm and 6.5 mm). The paper: "along a given axis, the shell curvature is greater when the
strut perpendicular to the axis is inserted first": along the wale axis, course-first curves more; along the
course axis, wale-first ("more" by the magnitude of the curvature; its sign says arch or trough and turns over
with the piece). Each run says whether it converged; the direction is counted only over pairs that
both did. Beside the side view, the signless quadric measure the earlier study used, for comparison. Writes
benchmarks/results/insertion_order.json, docs/insertion_order.png and the ``insertion-order`` section.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import PAGE, publish, table
from tests.support.arcs import quadric_arcs

OUT = Path(__file__).resolve().parent / "results"
ORDERS = ("course-first", "wale-first")
STARTS = {"own": None, "lifted": 0.005, "lowered": -0.005}
FACES = ("membrane", "struts")
RESOLUTIONS = (0.005, 0.0065)  # the preset's mesh and a coarser one (the schema's finest is 5 mm)


def run(case: tuple[str, str, str, float]) -> dict[str, Any]:
    """One piece on its table: converged or why not, its side views along both axes, the quadric measure."""
    from core.shell.evaluation import evaluate
    from core.shell.metrics import side_view
    from core.shell.presets import preset

    order, start, face, resolution = case
    base = preset(f"study-1-20-table-{order}")
    update: dict[str, Any] = {"table_face": face, "membrane_resolution": resolution}
    if STARTS[start] is not None:
        update["upward_bias"] = STARTS[start]
    row: dict[str, Any] = {"order": order, "start": start, "face": face, "resolution": resolution}
    t0 = time.perf_counter()
    try:
        design = base.model_validate({**base.model_dump(), **update})
        ev = evaluate(design, compute="form")
    except ValueError as exc:  # not a design: say so, do not stop the study
        return {**row, "converged": False, "message": f"invalid: {exc}"[:300], "residual_rel": None,
                "seconds": time.perf_counter() - t0}
    row.update(upward_bias=design.upward_bias, seconds=time.perf_counter() - t0)
    res = ev.result
    row.update(converged=bool(res is not None and res.converged), message=res.message if res else "no result",
               residual_rel=res.residual_rel if res else None)
    if res is None or ev.cable_net is None:
        return row
    knit = res.nodes[:ev.cable_net.n_nodes]  # the piece's body: the knit's nodes (the struts' ends are among them)
    n = len(ev.pattern.ends)
    for name, axis in (("wale", (1.0, 0.0)), ("course", (0.0, 1.0))):
        view = side_view(knit, np.array(axis))
        row[f"{name}_chord"], row[f"{name}_height"], row[f"{name}_curvature"] = view.chord, view.height, \
            view.curvature
    row["quadric_wale"], row["quadric_course"] = quadric_arcs(res.nodes[:n])
    row["max_height"] = float(knit[:, 2].max())
    row["on_table"] = int(np.sum(knit[:, 2] <= 1e-6))
    row["knit_nodes"] = int(len(knit))
    return row


def _plain(value: Any) -> Any:
    """numpy scalars as Python's, for JSON."""
    return value.item() if hasattr(value, "item") else str(value)


def _direction(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """For each start, face and resolution where both orders converged: does each axis curve more with the
    perpendicular strut first (wale axis: course-first; course axis: wale-first)?"""
    out = []
    keyed = {(r["order"], r["start"], r["face"], r["resolution"]): r for r in rows}
    for start, face, res in itertools.product(STARTS, FACES, RESOLUTIONS):
        cf, wf = keyed.get(("course-first", start, face, res)), keyed.get(("wale-first", start, face, res))
        if not (cf and wf and cf["converged"] and wf["converged"]):
            out.append({"start": start, "face": face, "resolution": res, "both_converged": False})
            continue
        out.append({"start": start, "face": face, "resolution": res, "both_converged": True,
                    # "curves more": the magnitude (the sign says arch or trough, and turns with the face)
                    "wale_axis": bool(abs(cf["wale_curvature"]) > abs(wf["wale_curvature"])),
                    "course_axis": bool(abs(wf["course_curvature"]) > abs(cf["course_curvature"])),
                    "quadric_wale_axis": bool(cf["quadric_wale"] > wf["quadric_wale"]),
                    "quadric_course_axis": bool(wf["quadric_course"] > cf["quadric_course"])})
    return out


def _plot(rows: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, name in zip(axes, ("wale", "course"), strict=True):
        labels, values, colours = [], [], []
        for r in rows:
            if not r["converged"]:
                continue
            labels.append(f"{r['order'][:1]}{r['start'][:2]} {r['face'][:1]} {r['resolution'] * 1e3:g}")
            values.append(r[f"{name}_curvature"])
            colours.append("#1f77b4" if r["order"] == "course-first" else "#d62728")
        ax.bar(range(len(values)), values, color=colours)
        ax.set_xticks(range(len(values)), labels, rotation=90, fontsize=7)
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(f"along the {name} axis (blue: course-first, red: wale-first)", fontsize=9)
        ax.set_ylabel("side-view curvature 8h/(c^2+4h^2), 1/m (signed)")
    fig.tight_layout()
    fig.savefig(PAGE.parent / "insertion_order.png", dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--report", action="store_true", help="write the section again from the last run's JSON")
    args = parser.parse_args()
    cases = list(itertools.product(ORDERS, STARTS, FACES, RESOLUTIONS))
    rows: list[dict[str, Any]] = []
    if args.report:
        rows = json.loads((OUT / "insertion_order.json").read_text())["runs"]
        cases = []
    with ProcessPoolExecutor(args.processes) as pool:
        for k, row in enumerate(pool.map(run, cases), 1):
            rows.append(row)
            print(f"[{k}/{len(cases)}] {row['order']:12s} {row['start']:7s} {row['face']:8s} "
                  f"{row['resolution'] * 1e3:g} mm: {'converged' if row['converged'] else 'NOT converged'} "
                  f"({row['seconds']:.0f} s)" + (f", wale {row['wale_curvature']:+.2f}, course "
                                                 f"{row['course_curvature']:+.2f} 1/m" if "wale_curvature" in row
                                                 else f": {row['message'][:80]}"), flush=True)
    directions = _direction(rows)
    OUT.mkdir(exist_ok=True)
    (OUT / "insertion_order.json").write_text(json.dumps({"runs": rows, "directions": directions}, indent=1,
                                                         default=_plain))
    _plot(rows)
    body = table(["order", "start", "face", "mesh (mm)", "converged", "wale chord / height (mm)",
                  "wale curvature (1/m)", "course chord / height (mm)", "course curvature (1/m)", "quadric w / c",
                  "on table", "s"],
                 [[r["order"], r["start"], r["face"], f"{r['resolution'] * 1e3:g}", "yes" if r["converged"] else
                   f"no ({r['residual_rel']:.2g})" if r["residual_rel"] is not None else "no",
                   f"{r['wale_chord'] * 1e3:.0f} / {r['wale_height'] * 1e3:+.1f}" if "wale_chord" in r else "-",
                   f"{r['wale_curvature']:+.2f}" if "wale_curvature" in r else "-",
                   f"{r['course_chord'] * 1e3:.0f} / {r['course_height'] * 1e3:+.1f}" if "course_chord" in r else "-",
                   f"{r['course_curvature']:+.2f}" if "course_curvature" in r else "-",
                   f"{r['quadric_wale']:.2f} / {r['quadric_course']:.2f}" if "quadric_wale" in r else "-",
                   f"{r.get('on_table', '-')} of {r.get('knit_nodes', '-')}", f"{r['seconds']:.0f}"] for r in rows])
    judged = [d for d in directions if d["both_converged"]]
    count = {k: sum(bool(d[k]) for d in judged) for k in ("wale_axis", "course_axis", "quadric_wale_axis",
                                                           "quadric_course_axis")}
    converged = sum(r["converged"] for r in rows)
    body += (f"\n\n{converged} of {len(rows)} pieces converged; {len(judged)} of {len(directions)} start, face and "
             f"mesh combinations have both orders converged. The paper's direction, by the side view: along the wale "
             f"axis course-first curves more in {count['wale_axis']} of {len(judged)}, along the course axis "
             f"wale-first curves more in {count['course_axis']} of {len(judged)}; by the quadric measure "
             f"{count['quadric_wale_axis']} and {count['quadric_course_axis']} of {len(judged)}. "
             f"({sum(r['seconds'] for r in rows):.0f} s of solves.) ![side views](insertion_order.png)")
    print(body)
    publish("insertion-order", f"python -m benchmarks.insertion_order --processes {args.processes}", body)


if __name__ == "__main__":
    main()
