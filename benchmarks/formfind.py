"""Form-finding benchmark: knitshell against its peers on the same networks, in one run.

    python -m benchmarks.formfind [--sizes 1,10,100]

For each network size and tolerance it reports time, the achieved relative residual (one shared
definition, measured on every solver's output) and the geometric error against a reference
solved by knitshell to 1e-13. Writes benchmarks/results/formfind.json and formfind.png.
Networks (benchmarks/networks.py): the pavilion-2019 preset's shell (180 nodes), a refinement with
about 10x the nodes, and a synthetic 100x petal shell; ground contact off, since no peer has one.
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
from core.newton import residual_norms
from core.solve import SOLVER_VERSION, SolverOptions, solve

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
        "from benchmarks.networks import pavilion_network; from core.solve import solve, SolverOptions;"
        "net, lift, _ = pavilion_network(1); solve(net, options=SolverOptions(perturbation=lift));"
        "print(time.perf_counter() - t)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", default="1,10",
                        help="network scales, comma-separated: 1 is the 180-node pavilion-sized "
                             "network, 10 and 100 are 10x and 100x larger")
    args = parser.parse_args()
    scales = [int(s) for s in args.sizes.split(",")]
    solve(pavilion_network(1)[0], options=SolverOptions())  # warm the compiled kernels
    rows = []
    for scale in scales:
        net, lift, label = pavilion_network(scale)
        t0 = time.perf_counter()
        ref = solve(net, options=SolverOptions(tolerance=1e-13, perturbation=lift, max_seconds=900,
                                               max_iterations=10**9, compute_stability=False))
        ref_s = time.perf_counter() - t0
        print(f"\n== {label}: {net.n_nodes} nodes, {net.n_members} members: reference {ref.status.value} "
              f"rel {ref.residual_rel:.1e} in {ref_s:.2f} s")
        for name, (peer_scales, budget) in PLAN.items():
            if scale not in peer_scales:
                continue
            tols = TOLERANCES if name != "musclepy" else [1e-3]
            for tol in tols:
                repeats = 5 if (name == "knitshell" and scale == 1) else 1
                times = []
                try:
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        x, status = PEERS[name](net, lift, tol, budget)
                        times.append(time.perf_counter() - t0)
                except Exception as exc:  # a peer's failure is a result, not a crash
                    rows.append(dict(scale=scale, nodes=net.n_nodes, members=net.n_members, solver=name,
                                     tolerance=tol, status=f"error: {exc!r}"[:200]))
                    print(f"  {name:18s} tol {tol:.0e}: error {exc!r}"[:160])
                    continue
                _, rel, _, _ = residual_norms(net, x)
                err = float(np.max(np.linalg.norm(x - ref.nodes, axis=1)))
                row = dict(scale=scale, nodes=net.n_nodes, members=net.n_members, solver=name,
                           tolerance=tol, status=status, seconds=statistics.median(times),
                           residual_rel=rel, geometric_error_m=err, repeats=repeats)
                rows.append(row)
                print(f"  {name:18s} tol {tol:.0e}: {status:15s} {row['seconds'] * 1e3:10.2f} ms  "
                      f"rel {rel:.1e}  error {err:.1e} m")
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
    plot(rows, OUT / "formfind.png")
    print(f"wrote {OUT / 'formfind.json'} and {OUT / 'formfind.png'}")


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
