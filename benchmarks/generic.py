"""The engine on networks beyond the design model: prestressed cable nets with a fixed
boundary, hanging nets, tensegrity prisms and towers of prisms, against compas_dr and scipy in the
same run.

    python -m benchmarks.generic [--networks cable-net-10,...] [--tolerance 1e-6] [--budget 60]

Per network (``benchmarks.networks.GENERIC``): knitshell's full solve (form and stability verdict, the median of at
least 5 warm runs, more for a fast one, interleaved with the next two), the same with 0.9.0's method (every tangent
factored by qdldl, no stiffness continuation: ``linsolve.PARDISO_MIN_DOF`` and ``solver._stiffness_ladder``
switched off) and the largest distance between the two forms, without the verdict, and the peers (compas_dr's
viscous-damping relaxation, scipy's L-BFGS-B on the energy) to the same relative residual, measured on each output
with one definition.
Writes
``benchmarks/results/generic.json``, ``docs/generic.png`` and the ``generic`` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.networks import GENERIC
from benchmarks.peers import PEERS
from benchmarks.report import PAGE, publish, table
from core.engine import linsolve
from core.engine import solver as solver_module
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import residual_norms
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
BEFORE = "knitshell 0.9.0 (qdldl, no continuation)"


TIMING_SECONDS = 1.0
"""A fast solve is repeated until this much time has gone into it (at most MAX_REPEATS runs) and the median
taken: on this shared 2-core machine five runs of a 5 ms solve spread by a third."""
MAX_REPEATS = 200


PEER_REPEAT_BELOW = 5.0
"""A peer whose first run takes less than this (s) runs twice more and gives the median of the three, as
knitshell gives the median of five: measured, compas_dr's single run on cable-net-30 took from 950 to
1,757 ms on different runs of this benchmark."""


def _peer_time(fn: Any) -> tuple[float, Any]:
    times: list[float] = []
    out = None
    while len(times) < 3 and (not times or times[0] < PEER_REPEAT_BELOW):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _as_before(fn: Any) -> Any:
    """``fn`` run with 0.9.0's method: every tangent to qdldl, no stiffness continuation."""
    def run() -> Any:
        saved = linsolve.PARDISO_MIN_DOF, solver_module._stiffness_ladder
        try:
            linsolve.PARDISO_MIN_DOF = 1 << 62
            solver_module._stiffness_ladder = lambda *_: []  # type: ignore[assignment]
            return fn()
        finally:
            linsolve.PARDISO_MIN_DOF, solver_module._stiffness_ladder = saved
    return run


def _interleaved(fns: dict[str, Any], repeats: int) -> dict[str, tuple[float, Any]]:
    """The median seconds and last output of each of ``fns``, run in turn (one of each, again and again) so that
    a shared machine's slow spells fall on all of them alike: measured, timed one after the other, two identical
    solves of cable-net-10 came out 5.2 and 6.9 ms. At least ``repeats`` rounds, more while a round is short
    (TIMING_SECONDS of each, at most MAX_REPEATS rounds)."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    out: dict[str, Any] = {}
    rounds = 0
    while rounds < repeats or (min(sum(t) for t in times.values()) < TIMING_SECONDS and rounds < MAX_REPEATS):
        for label, fn in fns.items():
            t0 = time.perf_counter()
            out[label] = fn()
            times[label].append(time.perf_counter() - t0)
        rounds += 1
    return {k: (statistics.median(times[k]), out[k]) for k in fns}


def measure(name: str, tol: float, budget: float, peers: list[str]) -> list[dict[str, Any]]:
    net, lift, label = GENERIC[name]()
    opts = SolverOptions(tolerance=tol, perturbation=lift, max_seconds=budget, max_iterations=10**9)
    no_stab = SolverOptions(tolerance=tol, perturbation=lift, max_seconds=budget, max_iterations=10**9,
                            compute_stability=False)
    solve(net, options=opts)  # warm
    rows = []
    repeats = 5 if net.n_nodes <= 5000 else 1
    timed = _interleaved({"now": lambda: solve(net, options=opts),
                          "before": _as_before(lambda: solve(net, options=opts)),
                          "form": lambda: solve(net, options=no_stab)}, repeats)
    seconds, res = timed["now"]
    seconds_b, res_b = timed["before"]
    seconds_n, res_n = timed["form"]
    base = dict(network=name, label=label, nodes=net.n_nodes, members=net.n_members, tolerance=tol)
    rows.append(dict(base, solver="knitshell", status=res.status.value, seconds=seconds, residual_rel=res.residual_rel,
                     stable=res.stable, min_eigenvalue=res.min_stiffness_eigenvalue,
                     relaxation_steps=res.iterations, newton_steps=res.newton_iterations))
    rows[0]["distance_to_before_m"] = float(np.max(np.linalg.norm(res.nodes - res_b.nodes, axis=1)))
    rows.append(dict(base, solver=BEFORE, status=res_b.status.value,
                     seconds=seconds_b, residual_rel=res_b.residual_rel, stable=res_b.stable,
                     min_eigenvalue=res_b.min_stiffness_eigenvalue, relaxation_steps=res_b.iterations,
                     newton_steps=res_b.newton_iterations))
    rows.append(dict(base, solver="knitshell, form only", status=res_n.status.value, seconds=seconds_n,
                     residual_rel=res_n.residual_rel))
    for peer in peers:
        try:
            seconds_p, (x, status) = _peer_time(lambda p=peer: PEERS[p](net, lift, tol, budget))
            rel = residual_norms(net, x)[1]
            rows.append(dict(base, solver=peer, status=status, seconds=seconds_p, residual_rel=rel,
                             geometric_error_m=float(np.max(np.linalg.norm(x - res.nodes, axis=1)))))
        except Exception as exc:  # noqa: BLE001 - a peer's failure is a result
            rows.append(dict(base, solver=peer, status=f"error: {exc!r}"[:160]))
    for r in rows:
        print(f"  {name:16s} {r['solver']:34s} {r['status'][:24]:24s} "
              f"{r.get('seconds', float('nan')) * 1e3:10.1f} ms  rel {r.get('residual_rel', float('nan')):.1e}",
              flush=True)
    return rows


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["network"] for r in rows))
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    fig, ax = plt.subplots(figsize=(10, 4.5))
    width = 0.8 / len(solvers)
    for k, s in enumerate(solvers):
        ys = [next((r["seconds"] for r in rows if r["network"] == n and r["solver"] == s and "seconds" in r
                    and (r["status"] == "converged")), np.nan) for n in names]
        ax.bar(np.arange(len(names)) + k * width, ys, width, label=s)
    ax.set_yscale("log")
    ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2)
    ax.set_xticklabels(names, rotation=20, fontsize=8)
    ax.set_ylabel("time to the tolerance (s), converged runs only")
    ax.legend(fontsize=7)
    ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def _targets(rows: list[dict[str, Any]], mine: dict[str, float]) -> str:
    """The ratios per network: compas_dr's time over knitshell's where compas_dr converges, and
    the best converged peer's."""
    lines = ["| network | compas_dr / knitshell (converged) | best converged peer / knitshell |", "|---|---|---|"]
    for name, t in mine.items():
        done = [r for r in rows if r["network"] == name and r["solver"] in PEERS
                and not r["solver"].startswith("knitshell") and r.get("status") == "converged"]
        dr = next((f"{r['seconds'] / t:.1f}x" for r in done if r["solver"] == "compas_dr"), "does not converge")
        best = min(done, key=lambda r: r["seconds"], default=None)
        lines.append(f"| {name} | {dr} | " + (f"{best['solver']} {best['seconds'] / t:.1f}x |" if best else "none |"))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--networks", default=",".join(GENERIC))
    parser.add_argument("--tolerance", type=float, default=1e-6)
    parser.add_argument("--budget", type=float, default=60.0, help="seconds a peer may take on one network")
    parser.add_argument("--peers", default="compas_dr,scipy-lbfgs")
    args = parser.parse_args()
    peers = [p for p in args.peers.split(",") if p]
    rows = []
    for name in args.networks.split(","):
        rows += measure(name, args.tolerance, args.budget, peers)
    OUT.mkdir(exist_ok=True)
    (OUT / "generic.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "machine": platform.platform(),
                                                  "rows": rows}, indent=1))
    plot(rows, PAGE.parent / "generic.png")
    mine = {r["network"]: r["seconds"] for r in rows if r["solver"] == "knitshell"}
    body = [[r["network"], r["nodes"], r["solver"], r["status"][:40],
             f"{r['seconds'] * 1e3:.1f}" if "seconds" in r else "-",
             f"{r['residual_rel']:.1e}" if "residual_rel" in r else "-",
             f"{r['seconds'] / mine[r['network']]:.1f}x" if "seconds" in r and r["solver"] != "knitshell" else "",
             f"{r['distance_to_before_m']:.1e}" if "distance_to_before_m" in r else ""]
            for r in rows]
    text = table(["network", "nodes", "solver", "status", "ms", "rel. residual", "time / knitshell",
                  "form's distance to 0.9.0's (m)"], body)
    text += "\n\n" + _targets(rows, mine)
    print(text)
    publish("generic", f"python -m benchmarks.generic --tolerance {args.tolerance:g}",
            text + "\n\n![generic networks](generic.png)")


if __name__ == "__main__":
    main()
