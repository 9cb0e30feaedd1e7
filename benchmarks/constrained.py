"""Constrained design by gradients (issue 36, item 3): the campaigns' 'gradient' method against RBFOpt, random and
Latin-hypercube search, in one run, on the same spec.

    python -m benchmarks.constrained [--budget 40] [--seed 1]

The problem: the linear pavilion's least strut compression with its apex kept at 3.15 m or more, over the cables'
stiffness (60,000-150,000 N) and their anisotropy (2.5-4). A lower apex needs less compression, so the optimum lies
on the constraint. Every method runs ``core.explore.optimizer.search`` in this process on one ``CampaignSpec`` (as
a campaign's driver runs it, without the queue): the gradient method's evaluations are a form-finding and its
gradient (``local_differentiator``), the others' a form-finding. Reported: the best compression among the points
that keep the apex up, the evaluations and seconds until a method came within 0.1 % of the gradient method's
optimum. Writes ``benchmarks/results/constrained.json``, ``docs/constrained.png`` and the ``constrained`` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import PAGE, publish, table
from core.explore.objective import CampaignSpec
from core.explore.optimizer import local_differentiator, local_evaluator, search
from core.shell.presets import PRESETS
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
SPEC = {"preset": "pavilion-2019-linear", "variables": {"cable_ea": [60000, 150000], "anisotropy": [2.5, 4.0]},
        "objective": {"minimize": "max_strut_compression"}, "constraints": {"apex_height": [">=", 3.15]}}
APEX = 3.15
WITHIN = 1e-3
"""Relative distance to the optimum that counts as reached."""


def run(method: str, budget: int, seed: int) -> list[tuple[float, float | None]]:
    """(seconds since the start, the compression if the point keeps the apex up, else None), per evaluation."""
    spec = CampaignSpec.model_validate({**SPEC, "method": method, "budget": budget, "seed": seed, "parallelism": 1})
    base = PRESETS["pavilion-2019-linear"]
    t0 = time.perf_counter()
    trace: list[tuple[float, float | None]] = []
    if method == "gradient":
        differentiate = local_differentiator(spec, base)

        def timed(point: dict[str, float]) -> Any:
            value, metrics, gradient = differentiate(point)
            trace.append((time.perf_counter() - t0, _kept(metrics)))
            return value, metrics, gradient

        search(spec, lambda _: [], differentiate=timed)
        return trace
    record: list = []
    evaluate = local_evaluator(spec, base, record)

    def stamped(points: list[dict[str, float]]) -> list[float]:
        out = evaluate(points)
        for _, _, metrics in record[len(trace):]:
            trace.append((time.perf_counter() - t0, _kept(metrics)))
        return out

    search(spec, stamped)
    return trace


def _kept(metrics: Any) -> float | None:
    if not metrics or metrics.get("apex_height") is None or metrics["apex_height"] < APEX:
        return None
    return float(metrics["max_strut_compression"])


def summary(trace: list[tuple[float, float | None]], optimum: float) -> dict[str, Any]:
    best = np.minimum.accumulate([np.inf if v is None else v for _, v in trace])
    reached = np.flatnonzero(best <= optimum * (1 + WITHIN))
    return dict(evaluations=len(trace), best=float(best[-1]), kept=sum(v is not None for _, v in trace),
                to_optimum=int(reached[0]) + 1 if reached.size else None,
                seconds_to_optimum=float(trace[int(reached[0])][0]) if reached.size else None,
                seconds=float(trace[-1][0]), best_curve=[float(b) for b in best])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--budget", type=int, default=40)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    traces = {m: run(m, args.budget, args.seed) for m in ("gradient", "rbfopt", "random", "lhs")}
    optimum = min(v for _, v in traces["gradient"] if v is not None)
    rows = []
    for method, trace in traces.items():
        row = dict(method=method, **summary(trace, optimum))
        rows.append(row)
        print(f"  {method:9s} best {row['best']:10.1f} N  to the optimum: {row['to_optimum']}  "
              f"({row['evaluations']} evaluations, {row['kept']} keep the apex up, {row['seconds']:.1f} s)",
              flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "constrained.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "budget": args.budget,
                                                      "seed": args.seed, "optimum": optimum, "rows": rows}, indent=1))
    plot(rows, optimum, PAGE.parent / "constrained.png")
    body = table(["method", "evaluations", "keep the apex up", "best compression (N)", "over the optimum",
                  "evaluations to 0.1 %", "seconds to 0.1 %", "seconds"],
                 [[r["method"], r["evaluations"], r["kept"], f"{r['best']:.1f}", f"{r['best'] / optimum - 1:.2e}",
                   r["to_optimum"] if r["to_optimum"] is not None else "not reached",
                   f"{r['seconds_to_optimum']:.2f}" if r["seconds_to_optimum"] is not None else "-",
                   f"{r['seconds']:.1f}"] for r in rows])
    publish("constrained", f"python -m benchmarks.constrained --budget {args.budget} --seed {args.seed}",
            body + "\n\n![best compression that keeps the apex up, by evaluation](constrained.png)")


def plot(rows: list[dict[str, Any]], optimum: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        curve = np.array(r["best_curve"]) / optimum - 1.0
        ax.plot(range(1, len(curve) + 1), np.where(np.isfinite(curve), np.maximum(curve, 1e-7), np.nan),
                label=r["method"], marker="." if r["method"] == "gradient" else None)
    ax.axhline(WITHIN, color="0.5", ls=":", lw=1)
    ax.set_yscale("log")
    ax.set_xlabel("evaluations")
    ax.set_ylabel("best compression over the optimum, - 1")
    ax.set_title("least strut compression, apex >= 3.15 m (linear pavilion)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
