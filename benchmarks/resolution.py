"""Membrane resolution: each metric per resolution level, its discretization error
(Richardson extrapolation from the three finest converged levels of ratio 2, with the observed order),
and run time against that error.

    python -m benchmarks.resolution [--levels 0,0.2,0.1,0.05,0.025] [--max-seconds 120]
                                    [--cases pavilion-2019,pavilion-2019-weightless,four-petal-weightless]

Each level is one ``evaluate`` of the design at that ``membrane_resolution`` (level 0: unset), the
way a job runs it (through its coarser levels), timed whole; the structure stage (load cases,
utilizations) where the mesh has at most ``--structure-nodes`` nodes. A level that does not converge
within ``--max-seconds`` a solve (no step limit) is reported with its status and left out of the extrapolation.

Writes ``benchmarks/results/resolution.json``, ``docs/resolution.png`` (time against relative error, one
curve per metric, beside the solver-residual curve of ``benchmarks/results/formfind.json`` when that
exists) and the ``resolution`` section of docs/benchmarks.md. Nothing is asserted here.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from benchmarks.report import PAGE, publish, table
from core.shell.evaluation import DEFAULT_SOLVER, evaluate
from core.shell.metrics import richardson
from core.shell.presets import PRESETS
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
CASES: dict[str, dict[str, Any]] = {
    "pavilion-2019": dict(PRESETS["pavilion-2019"]),
    "pavilion-2019-weightless": {**PRESETS["pavilion-2019"], "self_weight": False},
    "four-petal-weightless": {**PRESETS["pavilion-2019"], "n_petals": 4, "hub_radius": 0.9, "self_weight": False},
}
METRICS = ("apex_height", "footprint_diameter", "overhang_diameter", "min_opening_height", "curvature_wale",
           "curvature_course", "max_strut_compression", "max_knit_tension", "max_strut_utilization",
           "max_membrane_utilization")


def run_level(params: dict[str, Any], h: float | None, max_seconds: float, structure_nodes: int) -> dict[str, Any]:
    from core.shell.design import Design

    design = Design.model_validate({**params, "membrane_resolution": h})
    compute = "structure" if design.membrane_nodes_estimate <= structure_nodes else "form"
    t0 = time.perf_counter()
    ev = evaluate(design, compute=compute, solver=replace(DEFAULT_SOLVER, max_seconds=max_seconds,
                                                          max_iterations=10**9))  # bounded by time alone
    seconds = time.perf_counter() - t0
    m = ev.metrics
    return {"membrane_resolution": h, "membrane_nodes": m.get("membrane_nodes"), "status": m.get("status"),
            "stable": m.get("stable"), "stage": m.get("stage"), "seconds": seconds,
            "levels_solved": [{"h": lv.net.resolution, "nodes": lv.net.n_nodes, "status": lv.result.status.value,
                               "ms": lv.result.solve_ms, "relaxation_steps": lv.result.iterations,
                               "newton_steps": lv.result.newton_iterations} for lv in ev.levels],
            **{k: m.get(k) for k in METRICS}}


def extrapolate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Each metric's limit, error and order from the three finest converged levels that halve h."""
    fine = [r for r in rows if r["membrane_resolution"] is not None and r["status"] == "converged"]
    fine.sort(key=lambda r: -r["membrane_resolution"])
    chain: list[dict[str, Any]] = []
    for r in fine:  # the longest run of halvings ending at the finest converged level
        if chain and abs(chain[-1]["membrane_resolution"] / r["membrane_resolution"] - 2.0) > 1e-6:
            chain = []
        chain.append(r)
    out: dict[str, Any] = {"levels": [r["membrane_resolution"] for r in chain[-3:]]}
    for k in METRICS:
        values = [r[k] for r in chain[-3:] if r.get(k) is not None]
        if len(values) < 2 or len(values) < len(chain[-3:]):
            continue
        est = richardson(values)
        out[k] = {"limit": est.value, "error": est.error, "order": est.order,
                  "relative_error": est.error / abs(est.value) if est.value else None}
    return out


def plot(results: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [c for c in results if any(r["status"] == "converged" and r["membrane_resolution"]
                                        for r in results[c]["levels"])]  # a case with no converged level: no curve
    fig, axes = plt.subplots(1, len(cases) + 1, figsize=(5 * (len(cases) + 1), 4), squeeze=False)
    for ax, name in zip(axes[0], cases, strict=False):
        rows, ext = results[name]["levels"], results[name]["extrapolation"]
        for k in METRICS:
            if k not in ext or not ext[k]["limit"] or ext[k]["order"] is None:
                continue  # no observed order: the finest value is no limit to measure errors against
            # the form-finding time (every level a job solves on its way), not the load cases
            pts = sorted((sum(lv["ms"] for lv in r["levels_solved"]) / 1e3,
                          abs(r[k] - ext[k]["limit"]) / abs(ext[k]["limit"])) for r in rows
                         if r["status"] == "converged" and r.get(k) is not None)
            if pts and max(e for _, e in pts) > 1e-9:  # a metric no level changes has no curve
                ax.loglog([max(e, 1e-6) for _, e in pts], [t for t, _ in pts], "o-", label=k, ms=3)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("relative error against the extrapolated limit")
        ax.set_ylabel("form-finding time, all levels (s)")
        ax.invert_xaxis()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    ax = axes[0][-1]
    ff = OUT / "formfind.json"
    if ff.exists():
        rows = [r for r in json.loads(ff.read_text())["rows"] if r["solver"] == "knitshell" and "seconds" in r]
        for scale in sorted({r["scale"] for r in rows}):
            pts = [r for r in rows if r["scale"] == scale]
            ax.loglog([max(p["residual_rel"], 1e-16) for p in pts], [p["seconds"] for p in pts], "o-",
                      label=f"{pts[0]['nodes']} nodes")
        ax.invert_xaxis()
    ax.set_title("solver residual (benchmarks.formfind)", fontsize=9)
    ax.set_xlabel("achieved relative residual")
    ax.set_ylabel("time (s)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _fmt(v: Any, spec: str = ".4g") -> str:
    return "-" if v is None else format(v, spec) if isinstance(v, float) else str(v)


def replot() -> None:
    """The plot again from the last run's results (benchmarks/results/resolution.json)."""
    plot(json.loads((OUT / "resolution.json").read_text())["cases"], PAGE.parent / "resolution.png")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--levels", default="0,0.2,0.1,0.05,0.025",
                        help="membrane resolutions, m (0: level 0, the net on the strut ends)")
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--max-seconds", type=float, default=120.0, help="per solve")
    parser.add_argument("--structure-nodes", type=int, default=700,
                        help="run the load cases where the mesh has at most this many nodes")
    parser.add_argument("--merge", action="store_true",
                        help="keep the other cases of the last run's results (re-run some cases only)")
    args = parser.parse_args()
    levels = [float(v) or None for v in args.levels.split(",")]
    results: dict[str, Any] = {}
    last = OUT / "resolution.json"
    if args.merge and last.exists():
        results = json.loads(last.read_text())["cases"]
    for name in args.cases.split(","):
        rows = []
        for h in levels:
            row = run_level(CASES[name], h, args.max_seconds, args.structure_nodes)
            rows.append(row)
            print(f"{name:28s} h={_fmt(h):6s} nodes={row['membrane_nodes']:6d} {row['status']:15s} "
                  f"{row['seconds']:8.1f} s apex {_fmt(row['apex_height'])} opening {_fmt(row['min_opening_height'])} "
                  f"knit {_fmt(row['max_knit_tension'])} N/m strut {_fmt(row['max_strut_compression'])} N", flush=True)
        results[name] = {"levels": rows, "extrapolation": extrapolate(rows)}
        OUT.mkdir(exist_ok=True)
        (OUT / "resolution.json").write_text(json.dumps(
            {"solver_version": SOLVER_VERSION, "machine": platform.platform(), "cases": results}, indent=1))
    plot(results, PAGE.parent / "resolution.png")
    body = ""
    for name, res in results.items():
        rows = [[_fmt(r["membrane_resolution"]), r["membrane_nodes"], r["status"], f"{r['seconds']:.1f}",
                 *(_fmt(r.get(k)) for k in METRICS)] for r in res["levels"]]
        ext = res["extrapolation"]
        rows.append(["limit", "", f"from {ext['levels']}", "", *(_fmt(ext[k]["limit"]) if k in ext else "-"
                                                               for k in METRICS)])
        rows.append(["error of the finest", "", "", "", *(_fmt(ext[k]["error"], ".2g") if k in ext else "-"
                                                          for k in METRICS)])
        rows.append(["observed order", "", "", "", *(_fmt(ext[k]["order"], ".2f") if k in ext else "-"
                                                     for k in METRICS)])
        body += f"\n\n`{name}`:\n\n" + table(["h (m)", "nodes", "status", "s", *METRICS], rows)
    print(body)
    publish("resolution", f"python -m benchmarks.resolution --levels {args.levels} --max-seconds "
                          f"{args.max_seconds:g}", body + "\n\n![time against error](resolution.png)")
    print(f"wrote {OUT / 'resolution.json'} and {PAGE.parent / 'resolution.png'}")


if __name__ == "__main__":
    main()
