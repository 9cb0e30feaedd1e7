"""Inverse design (issue 36, item 3): the gradient-based fit against RBFOpt and random search, in one run.

    python -m benchmarks.inverse [--budget 60] [--seed 0]

Targets, each in the shell's frame:
- **reachable**: the form of the linear pavilion with hidden membrane stiffnesses (cable_ea 5,000 N and anisotropy
  2.3 against the preset's 100,000 N and 3.0), from the preset's values;
- **unreachable**: a hemisphere over the pavilion's footprint (radius half its footprint diameter).

Every method minimises the same thing, the RMS of the form's membrane nodes' distances to the target along its
normal (``core.explore.fit.distance_to_target``), over the same box (cable_ea 1,000-200,000 N, anisotropy 1-5):
``fit_to_target`` (bounded Gauss-Newton on the form's gradients: an evaluation is a form-finding and its gradient),
RBFOpt (MSRSM, genetic global search, seeded; as the campaigns run it) and uniform random search (seeded). Reported:
evaluations and seconds to 1 cm RMS, the best RMS within the budget. Writes ``benchmarks/results/inverse.json``,
``docs/inverse.png`` and the ``inverse`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import io
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.report import PAGE, publish, table
from core.explore.fit import distance_to_target, fit_to_target, form_surface
from core.explore.gradients import GRADIENT_SOLVER
from core.explore.objective import apply_point
from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.presets import preset
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
HIDDEN = {"cable_ea": 5000.0, "anisotropy": 2.3}
BOX = {"cable_ea": (1000.0, 200000.0), "anisotropy": (1.0, 5.0)}
GOAL = 0.01
"""RMS distance, m, the issue asks for on reachable targets."""


def targets(base: dict[str, Any]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    import trimesh

    hidden = evaluate(Design(**apply_point(base, HIDDEN)), compute="form", solver=GRADIENT_SOLVER)
    start = evaluate(Design(**base), compute="form", solver=GRADIENT_SOLVER)
    radius = 0.5 * float(start.metrics["footprint_diameter"])
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    up = sphere.triangles_center[:, 2] >= 0.0
    dome = trimesh.Trimesh(sphere.vertices, sphere.faces[up], process=True)
    return {"reachable (hidden stiffnesses)": form_surface(hidden),
            "unreachable (hemisphere of the footprint)": (np.asarray(dome.vertices), np.asarray(dome.faces))}


class _Counter:
    """The RMS distance of a parameter point's form, each call timed and recorded."""

    def __init__(self, base: dict[str, Any], target: tuple[np.ndarray, np.ndarray]) -> None:
        self.base, self.target = base, target
        self.trace: list[tuple[float, float]] = []  # (seconds since start, rms)
        self.t0 = time.perf_counter()

    def __call__(self, x: np.ndarray) -> float:
        point = dict(zip(BOX, map(float, x), strict=True))
        try:
            ev = evaluate(Design(**apply_point(self.base, point)), compute="form", solver=GRADIENT_SOLVER)
            rms = distance_to_target(ev, *self.target) if ev.result is not None and ev.result.converged else 1e3
        except ValueError:
            rms = 1e3
        self.trace.append((time.perf_counter() - self.t0, rms))
        return rms


def run_random(base: dict[str, Any], target: tuple[np.ndarray, np.ndarray], budget: int, seed: int
               ) -> list[tuple[float, float]]:
    f = _Counter(base, target)
    rng = np.random.default_rng(seed)
    lo, hi = np.array([b[0] for b in BOX.values()]), np.array([b[1] for b in BOX.values()])
    for _ in range(budget):
        f(lo + rng.random(len(BOX)) * (hi - lo))
    return f.trace


def run_rbfopt(base: dict[str, Any], target: tuple[np.ndarray, np.ndarray], budget: int, seed: int
               ) -> list[tuple[float, float]]:
    import rbfopt

    f = _Counter(base, target)
    lo, hi = np.array([b[0] for b in BOX.values()]), np.array([b[1] for b in BOX.values()])
    bb = rbfopt.RbfoptUserBlackBox(len(BOX), lo, hi, np.array(["R"] * len(BOX)), f)
    settings = rbfopt.RbfoptSettings(max_evaluations=budget, algorithm="MSRSM", global_search_method="genetic",
                                     do_local_search=False, rand_seed=seed, print_solver_output=False)
    np.random.seed(seed)  # noqa: NPY002 - RBFOpt draws from numpy's global RNG
    alg = rbfopt.RbfoptAlgorithm(settings, bb)
    alg.set_output_stream(io.StringIO())
    alg.optimize()
    return f.trace


def run_gradient(base: dict[str, Any], target: tuple[np.ndarray, np.ndarray], budget: int
                 ) -> list[tuple[float, float]]:
    t0 = time.perf_counter()
    stamps: list[float] = []  # when each evaluation was recorded (its gradient, if the method asks, comes after)
    fit = fit_to_target(base, list(BOX), *target, max_evaluations=budget,
                        progress=lambda _: stamps.append(time.perf_counter() - t0))
    return [(s, h["rms"] if h["rms"] is not None else 1e3) for s, h in zip(stamps, fit.history, strict=True)]


def summary(trace: list[tuple[float, float]]) -> dict[str, Any]:
    best = np.minimum.accumulate([r for _, r in trace])
    reached = np.flatnonzero(best <= GOAL)
    return dict(evaluations=len(trace), best_rms=float(best[-1]),
                to_goal=int(reached[0]) + 1 if reached.size else None,
                seconds_to_goal=float(trace[int(reached[0])][0]) if reached.size else None,
                seconds=float(trace[-1][0]), best_curve=[float(b) for b in best])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--budget", type=int, default=60)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    base = preset("pavilion-2019-linear").model_dump()
    evaluate(Design(**base), compute="form")  # warm
    rows = []
    for name, target in targets(base).items():
        for method, run in (("gradient (fit_to_target)", lambda t: run_gradient(base, t, args.budget)),
                            ("RBFOpt", lambda t: run_rbfopt(base, t, args.budget, args.seed)),
                            ("random", lambda t: run_random(base, t, args.budget, args.seed))):
            row = dict(target=name, method=method, **summary(run(target)))
            rows.append(row)
            print(f"  {name:42s} {method:26s} best {row['best_rms'] * 1e3:9.3f} mm  to 1 cm: {row['to_goal']}  "
                  f"({row['evaluations']} evaluations, {row['seconds']:.1f} s)", flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "inverse.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "budget": args.budget,
                                                  "seed": args.seed, "rows": rows}, indent=1))
    plot(rows, PAGE.parent / "inverse.png")
    body = table(["target", "method", "evaluations", "best RMS (mm)", "evaluations to 1 cm", "seconds to 1 cm",
                  "seconds"],
                 [[r["target"], r["method"], r["evaluations"], f"{r['best_rms'] * 1e3:.3g}",
                   r["to_goal"] if r["to_goal"] is not None else "not reached",
                   f"{r['seconds_to_goal']:.2f}" if r["seconds_to_goal"] is not None else "-", f"{r['seconds']:.1f}"]
                  for r in rows])
    gains = []
    for name in dict.fromkeys(r["target"] for r in rows):
        mine = {r["method"]: r for r in rows if r["target"] == name}
        g, rbf = mine["gradient (fit_to_target)"], mine["RBFOpt"]
        if g["to_goal"] and rbf["to_goal"]:
            gains.append(f"- {name}: the gradient fit took {g['to_goal'] / rbf['to_goal']:.2f} of RBFOpt's evaluations "
                         "to 1 cm")
        elif g["to_goal"]:
            gains.append(f"- {name}: the gradient fit reached 1 cm in {g['to_goal']} evaluations; RBFOpt did not in "
                         f"{rbf['evaluations']}")
    publish("inverse", f"python -m benchmarks.inverse --budget {args.budget} --seed {args.seed}",
            body + "\n\n" + "\n".join(gains) + "\n\n![best RMS by evaluation](inverse.png)")


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["target"] for r in rows))
    fig, axes = plt.subplots(1, len(names), figsize=(11, 4))
    for ax, name in zip(np.atleast_1d(axes), names, strict=True):
        for r in rows:
            if r["target"] == name:
                ax.plot(range(1, len(r["best_curve"]) + 1), np.array(r["best_curve"]) * 1e3, label=r["method"])
        ax.axhline(GOAL * 1e3, color="0.5", ls=":", lw=1)
        ax.set_yscale("log")
        ax.set_xlabel("evaluations")
        ax.set_ylabel("best RMS distance, mm")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


if __name__ == "__main__":
    main()
