"""Form-finding benchmark: knitshell against its peers on the same networks, in one run.

    python -m benchmarks.formfind [--sizes 1,10,100]

For each network size and tolerance it reports time, the achieved relative residual (one shared
definition, measured on every solver's output) and the geometric error against a reference
solved by knitshell to 1e-13. Writes benchmarks/results/formfind.json and docs/formfind.png.
Networks (benchmarks/networks.py): the pavilion-2019-linear preset's shell (180 nodes), a refinement with
about 10x the nodes, and a synthetic 100x petal shell; ground contact off, since no peer has one.

    python -m benchmarks.formfind --scaling [--sizes 1,10,100]

measures instead where the cost of a larger network goes: the relaxation steps (and seconds) the
engine's dynamic relaxation needs from the start to each decade of residual, and the relaxation
and Newton steps of a full solve to 1e-9, with the growth exponents against the node count.
Writes benchmarks/results/formfind-scaling.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.networks import pavilion_network
from benchmarks.peers import PEERS
from benchmarks.report import PAGE, publish, table
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import residual_norms
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
TOLERANCES = [1e-3, 1e-6, 1e-9, 1e-12]
# (peer, scales it runs on, seconds allowed per solve); MusclePy assembles dense 3N x 3N
# matrices every step (25 ms a step at 180 nodes here), so it gets one tolerance and a budget
PLAN = {
    "knitshell": ([1, 10, 100], 300.0),
    "knitshell-dr-only": ([1, 10], 60.0),
    "scipy-lbfgs": ([1, 10], 30.0),
    "compas_dr": ([1], 20.0),
    "musclepy": ([1], 30.0),
}


def cold_start_seconds() -> float:
    code = (
        "import time; t = time.perf_counter();"
        "from benchmarks.networks import pavilion_network; from core.engine.solver import solve, SolverOptions;"
        "net, lift, _ = pavilion_network(1); solve(net, options=SolverOptions(perturbation=lift));"
        "print(time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


SCALING_DECADES = [1e-1, 1e-2, 1e-3, 1e-4]
SCALING_MAX_STEPS = 200_000


def scaling(scales: list[int]) -> dict:
    """Relaxation steps to each residual decade, and a full solve's step counts, per network size."""
    from core.engine.relax import RELAX_CONVERGED, RelaxState, relax

    solve(pavilion_network(1)[0], options=SolverOptions())  # warm the compiled kernels
    sizes = []
    for scale in scales:
        net, lift, label = pavilion_network(scale)
        state = RelaxState(net.nodes + np.where(net.free, lift, 0.0))
        steps, t0, decades = 0, time.perf_counter(), []
        for tol in SCALING_DECADES:
            code = -1
            while code != RELAX_CONVERGED and steps < SCALING_MAX_STEPS:
                it, code, _, _ = relax(net, state, tol_rel=tol, max_iter=2000, limit=1e3 * net.size())
                steps += it
            decades.append(dict(tolerance=tol, reached=code == RELAX_CONVERGED, steps=steps,
                                seconds=time.perf_counter() - t0, apex_m=float(state.x[:, 2].max())))
        seconds = []
        for _ in range(3 if scale < 100 else 1):  # median of 3 where a solve is short
            t0 = time.perf_counter()
            res = solve(net, options=SolverOptions(tolerance=1e-9, perturbation=lift, max_seconds=300,
                                                   max_iterations=10**9, compute_stability=False))
            seconds.append(time.perf_counter() - t0)
        full = dict(status=res.status.value, seconds=statistics.median(seconds), relaxation_steps=res.iterations,
                    newton_steps=res.newton_iterations, apex_m=float(res.nodes[:, 2].max()))
        sizes.append(dict(scale=scale, label=label, nodes=net.n_nodes, members=net.n_members,
                          relaxation_to=decades, solve_1e9=full))
        print(f"== {label}: {net.n_nodes} nodes")
        for d in decades:
            print(f"  relaxation to {d['tolerance']:.0e}: {d['steps']:7d} steps {d['seconds']:8.2f} s "
                  f"apex {d['apex_m']:.3f} m{'' if d['reached'] else ' (not reached)'}")
        print(f"  solve to 1e-9: {full['status']} {full['seconds']:.2f} s, {full['relaxation_steps']} relaxation "
              f"+ {full['newton_steps']} Newton steps, apex {full['apex_m']:.3f} m")
    exponents = {}
    if len(sizes) > 1:
        n = np.log([s["nodes"] for s in sizes])
        for key, values in (("solve_seconds", [s["solve_1e9"]["seconds"] for s in sizes]),
                            ("relaxation_steps_to_1e-3", [s["relaxation_to"][2]["steps"] for s in sizes]),
                            ("newton_steps", [max(1, s["solve_1e9"]["newton_steps"]) for s in sizes])):
            exponents[key] = float(np.polyfit(n, np.log(values), 1)[0])
        print("growth exponents against the node count (1 = linear): "
              + ", ".join(f"{k} {v:.2f}" for k, v in exponents.items()))
    payload = dict(solver_version=SOLVER_VERSION, machine=platform.platform(), sizes=sizes, exponents=exponents)
    OUT.mkdir(exist_ok=True)
    (OUT / "formfind-scaling.json").write_text(json.dumps(payload, indent=1))
    print(f"wrote {OUT / 'formfind-scaling.json'}")
    body = [[s["nodes"], " / ".join(str(d["steps"]) for d in s["relaxation_to"][1:]),
             f"{s['solve_1e9']['seconds']:.3g} s",
             f"{s['solve_1e9']['relaxation_steps']} + {s['solve_1e9']['newton_steps']}"]
            for s in sizes]
    publish("formfind-scaling", f"python -m benchmarks.formfind --scaling --sizes {','.join(map(str, scales))}",
            table(["nodes", "relaxation steps to 1e-2 / 1e-3 / 1e-4", "solve to 1e-9", "relaxation + Newton steps"],
                  body) + "\n\nGrowth exponents against the node count (1 = linear): "
            + ", ".join(f"{k} {v:.2f}" for k, v in exponents.items()))
    return payload


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="1,10",
                        help="network scales, comma-separated: 1 is the 180-node pavilion-sized "
                             "network, 10 and 100 are 10x and 100x larger")
    parser.add_argument("--scaling", action="store_true",
                        help="instead: relaxation steps per residual decade and step counts per size")
    args = parser.parse_args()
    scales = [int(s) for s in args.sizes.split(",")]
    if args.scaling:
        scaling(scales)
        return
    solve(pavilion_network(1)[0], options=SolverOptions())  # warm the compiled kernels
    rows = []
    for scale in scales:
        rows += _measure(scale)
    ratios = _ratios(rows)
    print("\n== time ratio peer / knitshell (same network, same tolerance)")
    for r in ratios:
        print(f"  scale {r['scale']:3d} {r['peer']:18s} "
              f"tol {r['tolerance']:.0e}: {r['peer_over_knitshell']:9.1f}x  "
              f"(peer {r['peer_status']}, rel {r['peer_residual_rel']:.1e})")
    cold = cold_start_seconds()
    print(f"\ncold process, first solve of the 180-node network (imports and compiled-code load): "
          f"{cold:.2f} s")
    OUT.mkdir(exist_ok=True)
    payload = dict(solver_version=SOLVER_VERSION, machine=platform.platform(),
                   python=platform.python_version(), cold_start_s=cold, rows=rows, ratios=ratios)
    (OUT / "formfind.json").write_text(json.dumps(payload, indent=1))
    plot(rows, PAGE.parent / "formfind.png")
    print(f"wrote {OUT / 'formfind.json'} and {PAGE.parent / 'formfind.png'}")
    _publish(rows, ratios, cold, scales)


def _publish(rows: list[dict], ratios: list[dict], cold: float, scales: list[int]) -> None:
    ratio = {(r["scale"], r["peer"], r["tolerance"]): r["peer_over_knitshell"] for r in ratios}
    body = [[r["nodes"], r["solver"], f"{r['tolerance']:.0e}", r["status"],
             f"{r['seconds'] * 1e3:.1f}" if "seconds" in r else "-",
             f"{r['residual_rel']:.1e}" if "seconds" in r else "-",
             f"{r['geometric_error_m']:.1e}" if "seconds" in r else "-",
             f"{ratio[(r['scale'], r['solver'], r['tolerance'])]:.1f}x"
             if (r["scale"], r["solver"], r["tolerance"]) in ratio else ""] for r in rows]
    publish("formfind", f"python -m benchmarks.formfind --sizes {','.join(map(str, scales))}",
            f"Solver version {SOLVER_VERSION}; cold process, first solve of the 180-node network: {cold:.2f} s.\n\n"
            + table(["nodes", "solver", "tolerance", "status", "time (ms)", "achieved rel. residual",
                     "max node error vs reference (m)", "peer time / knitshell"], body))


def _measure(scale: int) -> list[dict]:
    """Every planned solver at every tolerance on the network of one scale, against a reference."""
    net, lift, label = pavilion_network(scale)
    t0 = time.perf_counter()
    ref = solve(net, options=SolverOptions(tolerance=1e-13, perturbation=lift, max_seconds=900,
                                           max_iterations=10**9, compute_stability=False))
    ref_s = time.perf_counter() - t0
    print(f"\n== {label}: {net.n_nodes} nodes, {net.n_members} members: reference {ref.status.value} "
          f"rel {ref.residual_rel:.1e} in {ref_s:.2f} s")
    rows = []
    for name, (peer_scales, budget) in PLAN.items():
        if scale not in peer_scales:
            continue
        for tol in TOLERANCES if name != "musclepy" else [1e-3]:
            repeats = 5 if (name == "knitshell" and scale == 1) else 1
            base = dict(scale=scale, nodes=net.n_nodes, members=net.n_members, solver=name, tolerance=tol)
            times = []
            try:
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    x, status = PEERS[name](net, lift, tol, budget)
                    times.append(time.perf_counter() - t0)
            except Exception as exc:  # a peer's failure is a result, not a crash
                rows.append(dict(base, status=f"error: {exc!r}"[:200]))
                print(f"  {name:18s} tol {tol:.0e}: error {exc!r}"[:160])
                continue
            _, rel, _, _ = residual_norms(net, x)
            err = float(np.max(np.linalg.norm(x - ref.nodes, axis=1)))
            row = dict(base, status=status, seconds=statistics.median(times), residual_rel=rel,
                       geometric_error_m=err, repeats=repeats)
            rows.append(row)
            print(f"  {name:18s} tol {tol:.0e}: {status:15s} {row['seconds'] * 1e3:10.2f} ms  "
                  f"rel {rel:.1e}  error {err:.1e} m")
    return rows


def _ratios(rows: list[dict]) -> list[dict]:
    """Each peer's time over knitshell's on the same network at the same tolerance."""
    ratios = []
    for row in rows:
        if row["solver"] == "knitshell" or "seconds" not in row:
            continue
        mine = [r for r in rows if r["solver"] == "knitshell" and r["scale"] == row["scale"]
                and r["tolerance"] == row["tolerance"] and "seconds" in r]
        if mine:
            ratios.append(dict(scale=row["scale"], peer=row["solver"], tolerance=row["tolerance"],
                               peer_over_knitshell=row["seconds"] / mine[0]["seconds"],
                               peer_status=row["status"], peer_residual_rel=row["residual_rel"]))
    return ratios


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scales = sorted({r["scale"] for r in rows})
    fig, axes = plt.subplots(1, len(scales), figsize=(5 * len(scales), 4), squeeze=False)
    for ax, scale in zip(axes[0], scales, strict=True):
        for name in PLAN:
            pts = [r for r in rows if r["scale"] == scale and r["solver"] == name and "seconds" in r]
            if not pts:
                continue
            ax.loglog([max(p["residual_rel"], 1e-16) for p in pts], [p["seconds"] for p in pts],
                      "o-", label=name)
        nodes = next(r["nodes"] for r in rows if r["scale"] == scale)
        ax.set_title(f"{nodes} nodes")
        ax.set_xlabel("achieved relative residual")
        ax.set_ylabel("time (s)")
        ax.invert_xaxis()
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
