"""What a gradient of every form metric costs (issue 36, item 2), against one evaluation and against the peer a
black-box campaign has: central differences of whole evaluations (two form-findings a parameter), in one run.

    python -m benchmarks.gradients [--designs pavilion-2019-linear,pavilion-weightless] [--parameters ...]

Each design is evaluated once to 1e-10 (timed: the evaluation), its gradient with respect to the parameters taken at
that form (timed: the gradient alone), and the same derivatives by central differences of whole evaluations at a
relative step of 1e-4 (timed). The table gives the three times, the gradient's cost over one evaluation (the issue
asks at most 2x for all metrics), the speed-up over the differences, and the largest disagreement between the two
(relative to the metric over the parameter). Where the two whole evaluations land on another equilibrium than the
base's (the apex's second difference larger than its first: the form-finding from the flat start is path dependent),
that parameter's differences are no reference and are left out of the disagreement, and named; so is a parameter in
which the gradient itself reports a metric or the residual not smooth (``Gradients.kinks``). Writes
``benchmarks/results/gradients.json``, ``docs/gradients.png`` and the ``gradients`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from benchmarks.report import PAGE, publish, table
from core.explore.gradients import GRADIENT_SOLVER, gradients
from core.explore.objective import apply_point
from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.presets import preset
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
STEP = 1e-4
PARAMETERS = "course_stretch,wale_stretch,row_spacing,cross_angle,wale_strut_lengths[0]"


def design(name: str) -> dict[str, Any]:
    if name == "pavilion-weightless":  # the physical model, weightless on pinned feet: one equilibrium
        base = preset("pavilion-2019").model_dump()
        return {**base, "self_weight": False, "footing": {"kind": "pin"}}
    return preset(name).model_dump()


def measure(name: str, parameters: list[str]) -> dict[str, Any]:
    params = design(name)
    evaluate(Design(**params), compute="form")  # warm: compiled kernels loaded, caches filled
    t0 = time.perf_counter()
    ev = evaluate(Design(**params), compute="form", solver=GRADIENT_SOLVER)
    t_eval = time.perf_counter() - t0
    t0 = time.perf_counter()
    g = gradients(params, parameters, evaluation=ev)
    t_grad = time.perf_counter() - t0
    t0 = time.perf_counter()
    worst, elsewhere = 0.0, []
    apex = g.metrics["apex_height"]
    for p in parameters:
        v = g.parameters[p]
        h = STEP * (abs(v) or 1.0)
        plus = evaluate(Design(**apply_point(params, {p: v + h})), compute="form", solver=GRADIENT_SOLVER).metrics
        minus = evaluate(Design(**apply_point(params, {p: v - h})), compute="form", solver=GRADIENT_SOLVER).metrics
        if abs(plus["apex_height"] + minus["apex_height"] - 2 * apex) > abs(plus["apex_height"] - minus["apex_height"]):
            elsewhere.append(p)  # a second difference larger than the first: the two sides found another form
            continue
        if any(k.startswith(f"{p}:") or f" in {p} " in k for k in g.kinks):
            continue  # the gradient says it is not smooth in p here: no claim to compare
        for m, row in g.gradient.items():
            fd = (plus[m] - minus[m]) / (2 * h)
            scale = max(abs(fd), abs(g.metrics[m]) / (abs(v) or 1.0))
            if scale > 0:
                worst = max(worst, abs(row[p] - fd) / scale)
    t_fd = time.perf_counter() - t0
    row = dict(design=name, nodes=int(ev.model.network.n_nodes) if ev.model else 0, parameters=parameters,
               metrics=len(g.gradient), evaluation_s=t_eval, gradient_s=t_grad, differences_s=t_fd,
               cost_over_evaluation=t_grad / t_eval, speedup_over_differences=t_fd / t_grad, worst_disagreement=worst,
               differentiable=g.differentiable, kinks=g.kinks, other_equilibrium=elsewhere, accuracy=g.accuracy,
               not_smooth=sorted({p for p in parameters for k in g.kinks if k.startswith(f"{p}:") or f" in {p} " in k}))
    print(f"  {name:22s} evaluation {t_eval:7.2f} s  gradient {t_grad:6.2f} s  differences {t_fd:7.2f} s  "
          f"worst {worst:.1e}  another equilibrium: {', '.join(elsewhere) or 'none'}", flush=True)
    return row


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for i, (key, label) in enumerate((("evaluation_s", "one evaluation"), ("gradient_s", "gradient, all metrics"),
                                      ("differences_s", "central differences of evaluations"))):
        ax.bar([j + 0.27 * (i - 1) for j in range(len(rows))], [r[key] for r in rows], width=0.27, label=label)
    ax.set_xticks(range(len(rows)))
    ax.set_xticklabels([f"{r['design']}\n{len(r['parameters'])} parameters, {r['metrics']} metrics" for r in rows],
                       fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("seconds")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--designs", default="pavilion-2019-linear,pavilion-weightless")
    parser.add_argument("--parameters", default=PARAMETERS)
    args = parser.parse_args()
    parameters = args.parameters.split(",")
    rows = [measure(name, parameters) for name in args.designs.split(",")]
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "gradients.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "rows": rows}, indent=1))
    plot(rows, PAGE.parent / "gradients.png")
    body = table(["design", "nodes", "parameters", "metrics", "evaluation (s)", "gradient (s)", "gradient / evaluation",
                  "differences (s)", "differences / gradient", "largest disagreement", "accuracy it reports",
                  "not smooth in (left out)", "the differences found another form (left out)"],
                 [[r["design"], r["nodes"], len(r["parameters"]), r["metrics"], f"{r['evaluation_s']:.2f}",
                   f"{r['gradient_s']:.2f}", f"{r['cost_over_evaluation']:.2f}", f"{r['differences_s']:.1f}",
                   f"{r['speedup_over_differences']:.0f}x", f"{r['worst_disagreement']:.1e}", f"{r['accuracy']:.1e}",
                   ", ".join(r["not_smooth"]) or "-", ", ".join(r["other_equilibrium"]) or "-"]
                  for r in rows])
    publish("gradients", "python -m benchmarks.gradients", body + "\n\n![gradient cost](gradients.png)")


if __name__ == "__main__":
    main()
