"""What a small net's warm solve costs, stage by stage, with the per-solve reuse (issue 35, item 3) and without it,
in the same run, against compas_dr.

    python -m benchmarks.overhead [--networks cable-net-10,hypar-16,prism-3,tower-10x4] [--batches 5]

A warm solve of a net of a few hundred nodes is nearly all fixed cost: the tangent's structure, the LDL^T's
ordering and symbolic analysis, the stability verdict's eigensolver, scipy's checks of every sparse matrix made.
Since 0.20.0 a solve reuses what it can (``core.engine.tangent.PATTERN_CACHE`` structures per process, a
structure's idle qdldl factorizations ``core.engine.linsolve.IDLE_FACTORS``, the members' arrays per network)
and finds the smallest eigenvalue by a compiled unrestarted Lanczos run on qdldl's factors
(``core.engine.stability.LANCZOS_STEPS``). "without reuse" switches those three off: 0.19.0's fixed costs.

Each row: the median over ``--batches`` batches of the mean warm solve time (each batch at least 0.5 s), and, from
as many batches again with every stage's calls timed (the timers add their own cost: the stage columns sum to the
timed batch's mean, a little above the untimed one), the time inside each stage in the fastest: input checks;
relaxation (with its stiffness continuation); the Newton polish, split into linearization (assembly), direction
(factorization and solve) and line search; the stability verdict; the result (residuals, forces) apart from the
verdict; and what is left (the solve's own glue). Writes ``benchmarks/results/overhead.json``,
``docs/overhead.png`` and the ``overhead`` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import collections
import functools
import json
import statistics
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.networks import GENERIC
from benchmarks.peers import PEERS
from benchmarks.report import PAGE, publish, table
from core.engine import linsolve, newton, stability, tangent
from core.engine import solver as solver_module
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import residual_norms
from core.versions import SOLVER_VERSION

OUT = Path(__file__).resolve().parent / "results"
DEFAULT = "cable-net-10,hypar-16,prism-3,tower-10x4"
BATCH_SECONDS = 0.5

STAGES = (
    ("input checks", solver_module, "_input_problems"),
    ("relaxation", solver_module, "relax"),
    ("continuation", solver_module, "_continuation"),
    ("Newton", solver_module, "newton_polish"),
    ("  linearize", newton, "_linearize"),
    ("  direction", newton, "_direction"),
    ("  line search", newton, "_line_search"),
    ("stability", solver_module, "stability"),
    ("result", solver_module, "_result"),
)
"""(label, module, function): the stages, each timed inclusively where the solver calls it."""


@contextmanager
def timed_stages(acc: collections.Counter[str]) -> Iterator[None]:
    """Every stage of :data:`STAGES` wrapped to add its time to ``acc`` while the block runs."""
    saved = []
    for label, module, name in STAGES:
        original = getattr(module, name)

        def wrapper(*args: Any, _f: Callable[..., Any] = original, _label: str = label, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return _f(*args, **kwargs)
            finally:
                acc[_label] += time.perf_counter() - t0

        functools.update_wrapper(wrapper, original)
        setattr(module, name, wrapper)
        saved.append((module, name, original))
    try:
        yield
    finally:
        for module, name, original in saved:
            setattr(module, name, original)


@contextmanager
def without_reuse() -> Iterator[None]:
    """0.19.0's fixed costs: no structure cache, no idle factorizations, ARPACK for the eigenvalue."""
    saved = tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS
    tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS = 0, 0, 0
    tangent.clear_patterns()
    try:
        yield
    finally:
        tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS = saved


def _batches(fn: Callable[[], Any], batches: int) -> tuple[list[float], dict[str, float], float]:
    """Mean seconds per call in each batch (the stages not timed), the stage times per call of the fastest of as
    many batches with the stages timed, and that batch's mean (the timers' own cost is in it)."""
    means, best = [], None
    for timed in (False, True):
        for _ in range(batches):
            acc: collections.Counter[str] = collections.Counter()
            calls, t0 = 0, time.perf_counter()
            with timed_stages(acc) if timed else _nothing():
                while calls == 0 or time.perf_counter() - t0 < BATCH_SECONDS:
                    fn()
                    calls += 1
            mean = (time.perf_counter() - t0) / calls
            if not timed:
                means.append(mean)
            elif best is None or mean < best[0]:
                best = (mean, {k: v / calls for k, v in acc.items()})
    assert best is not None
    return means, best[1], best[0]


def measure(name: str, batches: int, peers: list[str]) -> list[dict[str, Any]]:
    net, lift, label = GENERIC[name]()
    opts = SolverOptions(tolerance=1e-6, perturbation=lift)
    rows = []
    for mode in ("with reuse", "without reuse"):
        context = without_reuse() if mode == "without reuse" else _nothing()
        with context:
            res = solve(net, options=opts)  # warm: compiled, cached
            means, stages, timed_mean = _batches(lambda: solve(net, options=opts), batches)
        seconds = statistics.median(means)
        inner = sum(v for k, v in stages.items() if not k.startswith("  ") and k not in ("result", "relaxation"))
        # relaxation runs inside the continuation's copies and on its own; result holds the stability verdict
        stages["result"] = stages.get("result", 0.0) - stages.get("stability", 0.0)
        inner += stages["result"] + stages.get("relaxation", 0.0) - _inside_continuation(stages)
        rows.append(dict(network=name, label=label, nodes=net.n_nodes, members=net.n_members, mode=mode,
                         status=res.status.value, seconds=seconds, spread=[min(means), max(means)],
                         relaxation_steps=res.iterations, newton_steps=res.newton_iterations,
                         min_eigenvalue=res.min_stiffness_eigenvalue, stages=stages,
                         timed_seconds=timed_mean, glue=max(0.0, timed_mean - inner)))
        print(f"  {name:12s} {mode:14s} {seconds * 1e3:8.3f} ms  ({res.iterations} + {res.newton_iterations} steps)",
              flush=True)
    assert rows[0]["min_eigenvalue"] == rows[1]["min_eigenvalue"] or abs(
        rows[0]["min_eigenvalue"] - rows[1]["min_eigenvalue"]) <= 1e-9 * abs(rows[1]["min_eigenvalue"]), rows
    for peer in peers:
        try:
            times = []
            for _ in range(3):
                t0 = time.perf_counter()
                x, status = PEERS[peer](net, lift, 1e-6, 60.0)
                times.append(time.perf_counter() - t0)
            rows.append(dict(network=name, nodes=net.n_nodes, members=net.n_members, mode=peer, status=status,
                             seconds=statistics.median(times[1:]), residual_rel=residual_norms(net, x)[1]))
            print(f"  {name:12s} {peer:14s} {rows[-1]['seconds'] * 1e3:8.1f} ms  {status}", flush=True)
        except Exception as exc:  # noqa: BLE001 - a peer's failure is a result
            rows.append(dict(network=name, mode=peer, status=f"error: {exc!r}"[:160]))
    return rows


def _inside_continuation(stages: dict[str, float]) -> float:
    """The relaxation time spent inside the continuation (counted in both): none is told apart, so the
    continuation's whole time is taken as relaxation when it is the larger (it only relaxes)."""
    return min(stages.get("continuation", 0.0), stages.get("relaxation", 0.0))


@contextmanager
def _nothing() -> Iterator[None]:
    yield


def plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mine = [r for r in rows if r["mode"] in ("with reuse", "without reuse")]
    labels = [f"{r['network']}\n{r['mode']}" for r in mine]
    parts = ["input checks", "relaxation", "  linearize", "  direction", "  line search", "stability", "result"]
    fig, ax = plt.subplots(figsize=(10, 4.5))
    bottom = np.zeros(len(mine))
    for part in parts:
        ys = np.array([r["stages"].get(part, 0.0) * 1e3 for r in mine])
        ax.bar(range(len(mine)), ys, bottom=bottom, label=part.strip())
        bottom += ys
    ax.bar(range(len(mine)), [r["glue"] * 1e3 for r in mine], bottom=bottom, label="the rest", color="0.8")
    ax.set_xticks(range(len(mine)))
    ax.set_xticklabels(labels, fontsize=7)
    ax.set_ylabel("ms per warm solve (fastest timed batch)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def report(rows: list[dict[str, Any]], command: str) -> str:
    names = list(dict.fromkeys(r["network"] for r in rows))
    parts = ["input checks", "relaxation", "  linearize", "  direction", "  line search", "stability", "result"]
    body = [table(["network", "nodes", "mode", "ms (median of batches)", "spread", "steps", *[p.strip() for p in parts],
                   "the rest"],
                  [[r["network"], r["nodes"], r["mode"], f"{r['seconds'] * 1e3:.3f}",
                    f"{r['spread'][0] * 1e3:.2f}-{r['spread'][1] * 1e3:.2f}",
                    f"{r['relaxation_steps']} + {r['newton_steps']}",
                    *[f"{r['stages'].get(p, 0.0) * 1e3:.3f}" for p in parts], f"{r['glue'] * 1e3:.3f}"]
                   for r in rows if r["mode"] in ("with reuse", "without reuse")])]
    lines = ["| network | with reuse / without | compas_dr / knitshell |", "|---|---|---|"]
    for name in names:
        mine = {r["mode"]: r for r in rows if r["network"] == name}
        with_, without = mine["with reuse"]["seconds"], mine["without reuse"]["seconds"]
        dr = mine.get("compas_dr")
        ratio = (f"{dr['seconds'] / with_:.1f}x" if dr and dr.get("status") == "converged"
                 else f"compas_dr {dr['status'] if dr else 'not run'}")
        lines.append(f"| {name} | {with_ / without:.2f} | {ratio} |")
    body.append("\n".join(lines))
    body.append("![stage by stage](overhead.png)")
    return "\n\n".join(body)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--networks", default=DEFAULT)
    parser.add_argument("--batches", type=int, default=5)
    parser.add_argument("--peers", default="compas_dr")
    args = parser.parse_args()
    rows: list[dict[str, Any]] = []
    for name in args.networks.split(","):
        rows += measure(name, args.batches, [p for p in args.peers.split(",") if p])
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "overhead.json").write_text(json.dumps({"solver_version": SOLVER_VERSION, "rows": rows}, indent=1,
                                                  default=float))
    plot(rows, PAGE.parent / "overhead.png")
    command = "python -m benchmarks.overhead" + ("" if args.networks == DEFAULT else f" --networks {args.networks}")
    publish("overhead", command, report(rows, command))


if __name__ == "__main__":
    main()
