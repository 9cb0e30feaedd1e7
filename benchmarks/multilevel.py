"""A solver that scales: the multilevel form-finding of a resolution level against
today's method (one solve of that level from the flat start), on the same networks, in one run.

    python -m benchmarks.multilevel [--levels 0,0.2,0.1,0.05,0.0315,0.025] [--case pavilion-2019-weightless]
                                    [--max-seconds 120]

Per level: the nodes, the multilevel evaluation's time (``evaluate`` at ``compute="form"``: every
coarser level, the form metrics and the stability verdict, no load cases) and its relative residual,
and the direct solve's time and status (relaxation and Newton from the flat start, stability verdict
included, bounded by ``--max-seconds``). The fitted exponent of time against node count over the
levels the multilevel route converged on. Writes ``benchmarks/results/multilevel.json``,
``docs/multilevel.png`` and the ``multilevel`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import PAGE, publish, table
from benchmarks.resolution import CASES
from core.engine.solver import solve
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.evaluation import DEFAULT_SOLVER, evaluate
from core.shell.model import build_model
from core.shell.pattern import strut_pattern
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"


def measure(params: dict[str, Any], h: float | None, max_seconds: float) -> dict[str, Any]:
    design = Design.model_validate({**params, "membrane_resolution": h})
    opts = replace(DEFAULT_SOLVER, max_seconds=max_seconds, max_iterations=10**9)
    t0 = time.perf_counter()
    ev = evaluate(design, compute="form", solver=opts)
    multi = time.perf_counter() - t0
    assert ev.result is not None
    pattern = strut_pattern(design)
    model = build_model(pattern, cable_net(pattern, design), design)
    t0 = time.perf_counter()
    direct = solve(model.network, options=replace(opts, perturbation=model.perturbation))
    direct_s = time.perf_counter() - t0
    return {"membrane_resolution": h, "nodes": model.network.n_nodes, "members": model.network.n_members,
            "multilevel_s": multi, "multilevel_status": ev.result.status.value,
            "multilevel_residual": ev.result.residual_rel, "stable": ev.result.stable,
            "levels": [(lv.net.n_nodes, lv.result.status.value, round(lv.result.solve_ms), lv.result.iterations,
                        lv.result.newton_iterations) for lv in ev.levels],
            "direct_s": direct_s, "direct_status": direct.status.value, "direct_residual": direct.residual_rel,
            "apex_multilevel": float(ev.metrics["apex_height"]),
            "apex_direct": float(direct.nodes[:model.network.n_nodes, 2].max())}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--levels", default="0,0.2,0.1,0.05,0.0315,0.025")
    parser.add_argument("--case", default="pavilion-2019-weightless", choices=sorted(CASES))
    parser.add_argument("--max-seconds", type=float, default=120.0)
    args = parser.parse_args()
    evaluate(Design.model_validate(CASES[args.case]), compute="form")  # warm
    rows = []
    for v in args.levels.split(","):
        row = measure(CASES[args.case], float(v) or None, args.max_seconds)
        rows.append(row)
        print(f"h={v:7s} {row['nodes']:6d} nodes: multilevel {row['multilevel_status']:15s} "
              f"{row['multilevel_s']:8.2f} s | direct {row['direct_status']:15s} {row['direct_s']:8.2f} s | "
              f"levels {row['levels']}", flush=True)
    ok = [r for r in rows if r["multilevel_status"] == "converged"]
    exponent = float(np.polyfit(np.log([r["nodes"] for r in ok]), np.log([r["multilevel_s"] for r in ok]), 1)[0]) \
        if len(ok) > 1 else None
    ok_d = [r for r in rows if r["direct_status"] == "converged"]
    exponent_d = float(np.polyfit(np.log([r["nodes"] for r in ok_d]), np.log([r["direct_s"] for r in ok_d]), 1)[0]) \
        if len(ok_d) > 1 else None
    OUT.mkdir(exist_ok=True)
    (OUT / "multilevel.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "machine": platform.platform(),
                                                     "case": args.case, "rows": rows, "exponent": exponent,
                                                     "exponent_direct": exponent_d}, indent=1))
    _plot(rows, PAGE.parent / "multilevel.png", args.case)
    body = [[r["membrane_resolution"] or "level 0", r["nodes"], r["multilevel_status"], f"{r['multilevel_s']:.2f}",
             f"{r['multilevel_residual']:.1e}", r["direct_status"], f"{r['direct_s']:.2f}",
             f"{r['direct_s'] / r['multilevel_s']:.1f}x", f"{r['apex_multilevel']:.3f} / {r['apex_direct']:.3f}"]
            for r in rows]
    text = table(["h (m)", "nodes", "multilevel", "s", "rel. residual", "direct from flat", "s", "direct / multilevel",
                  "apex m (multilevel / direct)"], body)
    fit = "-" if exponent is None else f"{exponent:.2f}"
    fit_d = "-" if exponent_d is None else f"{exponent_d:.2f}"
    text += (f"\n\nFitted exponent of time against nodes, multilevel: {fit}; direct: {fit_d} (over the levels "
             "each converged on).\n\n![multilevel](multilevel.png)")
    print(text)
    publish("multilevel", f"python -m benchmarks.multilevel --case {args.case} --levels {args.levels} "
                          f"--max-seconds {args.max_seconds:g}", text)


def _plot(rows: list[dict[str, Any]], path: Path, case: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in (("multilevel", "multilevel (through the coarser levels)"),
                       ("direct", "direct, from the flat start")):
        pts = [(r["nodes"], r[f"{key}_s"], r[f"{key}_status"] == "converged") for r in rows]
        style = "o-" if key == "multilevel" else "s--"
        ax.loglog([p[0] for p in pts], [p[1] for p in pts], style, label=label)
        bad = [p for p in pts if not p[2]]
        if bad:
            ax.scatter([p[0] for p in bad], [p[1] for p in bad], marker="x", s=80, color="red", zorder=3)
    ax.set_xlabel("nodes")
    ax.set_ylabel("time to relative residual 1e-9 (s); x: not converged")
    ax.set_title(case, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
