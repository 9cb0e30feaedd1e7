"""The search of a campaign: RBFOpt (the seed's Opossum), random / Latin-hypercube baselines, or a gradient method.

Pure: points go out through ``evaluate`` (a batch of points in, their values out, in order;
the caller decides where they are computed) and the RBFOpt state comes back as bytes through
``on_state`` after every iteration. Given the same spec, the same values and the same state,
the same points come out: RBFOpt runs serially (its parallel mode is not reproducible), with
the settings that need no external solver (``MSRSM``, ``genetic`` global search, no local
search). ``parallelism`` is used where the points do not depend on each other: the initial
design (a seeded Latin hypercube of 2n + 1 points, given to RBFOpt as known nodes) and the
baselines.

Resuming: with ``state``, RBFOpt continues from its pickled self (its random state included);
without it, the initial design is drawn again from the seed, so a caller that remembers its
evaluations answers the repeated points without computing them again.

The ``gradient`` method (:func:`gradient_search`) is sequential quadratic programming (scipy's SLSQP) from the base
design, on variables scaled to [0, 1] by their bounds, with the metrics' gradients from ``differentiate`` (one
evaluation a point) and the spec's numeric constraints as the program's inequalities. It is deterministic: given
the same answers it asks for the same points, so a resumed campaign replays its recorded evaluations for free.
"""

from __future__ import annotations

import io
import pickle
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.explore.objective import CampaignSpec, linear_objective, point_of, smooth_constraints
from core.explore.sampling import sample

__all__ = ["Differentiate", "Point", "SearchResult", "gradient_search", "local_differentiator", "search"]

Point = dict[str, float]
Evaluate = Callable[[list[Point]], list[float]]
Differentiate = Callable[[Point], tuple[float, Mapping[str, Any] | None, Mapping[str, Mapping[str, float]] | None]]
"""A point in; out its value (the score, penalties included), its metrics and ``gradient[metric][variable]`` (both
None when the point failed or its form has no gradient)."""


@dataclass(frozen=True)
class SearchResult:
    best_value: float
    best_point: Point
    evaluations: int
    stopped: str


def _chunks(points: list[Point], size: int) -> list[list[Point]]:
    return [points[k:k + size] for k in range(0, len(points), size)]


def _evaluate_all(points: list[Point], evaluate: Evaluate, parallelism: int) -> list[float]:
    values: list[float] = []
    for chunk in _chunks(points, parallelism):
        values += evaluate(chunk)
    return values


def search(spec: CampaignSpec, evaluate: Evaluate, *, state: bytes | None = None,
           on_state: Callable[[bytes], None] | None = None, known: list[tuple[Point, float]] = (),  # type: ignore[assignment]
           target: float | None = None, differentiate: Differentiate | None = None) -> SearchResult:
    """Run the campaign's search to its budget (or the target); ``known`` seeds RBFOpt for free; the 'gradient'
    method evaluates through ``differentiate``."""
    if spec.method == "gradient":
        if differentiate is None:
            raise ValueError("method 'gradient': needs differentiate (values with the metrics' gradients)")
        return gradient_search(spec, differentiate)
    bounds = spec.bounds()
    names = list(bounds)
    integer = frozenset(n for n, (_, _, i) in bounds.items() if i)
    if spec.method in ("random", "lhs"):
        points = sample({n: (lo, hi) for n, (lo, hi, _) in bounds.items()}, method=spec.method, n=spec.budget,
                        seed=spec.seed, integer=integer)
        values = _evaluate_all(points, evaluate, spec.parallelism)
        k = int(np.argmin(values))
        return SearchResult(float(values[k]), points[k], len(values), "budget")
    return _rbfopt(spec, names, bounds, integer, evaluate, state, on_state, list(known), target)


class _Budget(Exception):
    """The budget is spent (ends the SLSQP run)."""


GRADIENT_TOLERANCE = 1e-10
"""SLSQP's tolerance on the objective between iterations (its ``ftol``): the budget usually ends the run first."""


def gradient_search(spec: CampaignSpec, differentiate: Differentiate) -> SearchResult:
    """SLSQP from the base design (clipped into the bounds) on the spec's linear objective and numeric constraints,
    to the budget; the best evaluated point by its score (penalties included: flags and text constraints count
    there)."""
    from scipy.optimize import minimize

    bounds = spec.bounds()
    names = list(bounds)
    lo = np.array([bounds[n][0] for n in names])
    span = np.array([bounds[n][1] - bounds[n][0] for n in names])
    weights = linear_objective(spec.objective)
    limits = smooth_constraints(spec.constraints)
    base = point_of(spec.base_params(), names) or {}
    u0 = np.array([np.clip((float(base[n]) - lo[k]) / span[k], 0.0, 1.0) if n in base else 0.5
                   for k, n in enumerate(names)])
    seen: dict[bytes, tuple[float, np.ndarray, dict[str, tuple[float, np.ndarray]]]] = {}
    best: list[tuple[float, Point, bool]] = []  # (score, point, it has metrics)
    scale: list[float] = []  # the objective over its magnitude at the first point that has one: SLSQP's is O(1)

    def at(u: np.ndarray) -> tuple[float, np.ndarray, dict[str, tuple[float, np.ndarray]]]:
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        key = u.tobytes()
        if key in seen:
            return seen[key]
        if len(best) >= spec.budget:
            raise _Budget
        point = {n: float(lo[k] + u[k] * span[k]) for k, n in enumerate(names)}
        value, metrics, gradient = differentiate(point)
        best.append((value, point, metrics is not None))
        if metrics is None or gradient is None or any(_number(metrics, m) is None for m in weights):
            worst = max((f for f, _, _ in seen.values()), default=value)
            out = (worst + max(1.0, abs(worst)), np.zeros(len(names)), {m: (-1.0, np.zeros(len(names)))
                                                                         for m in limits})
        else:
            f = sum(w * float(metrics[m]) for m, w in weights.items())
            if not scale:
                scale.append(max(abs(f), 1e-12))
            f /= scale[0]
            df = sum(w * _row(gradient, m, names) for m, w in weights.items()) * span / scale[0]
            cons = {}
            for m, (sign, threshold) in limits.items():
                v = _number(metrics, m)
                unit = max(1.0, abs(threshold))
                cons[m] = ((-1.0, np.zeros(len(names))) if v is None else
                           (sign * (v - threshold) / unit, sign * _row(gradient, m, names) * span / unit))
            out = (float(f), np.asarray(df, dtype=float), cons)
        seen[key] = out
        return out

    constraints = [{"type": "ineq", "fun": (lambda u, m=m: at(u)[2][m][0]), "jac": (lambda u, m=m: at(u)[2][m][1])}
                   for m in limits]
    stopped = "budget"
    try:
        res = minimize(lambda u: at(u)[0], u0, jac=lambda u: at(u)[1], method="SLSQP", bounds=[(0.0, 1.0)] * len(u0),
                       constraints=constraints, options={"maxiter": spec.budget, "ftol": GRADIENT_TOLERANCE})
        stopped = "converged" if res.success else f"stopped: {res.message}"
    except _Budget:
        pass
    # the best by score among the points that have metrics (a failed point's score, FAILED, may lie below an
    # objective of thousands of newtons)
    value, point, _ = min(best, key=lambda e: (not e[2], e[0]))
    return SearchResult(float(value), point, len(best), stopped)


def _number(metrics: Mapping[str, Any], name: str) -> float | None:
    v = metrics.get(name)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) else None


def _row(gradient: Mapping[str, Mapping[str, float]], metric: str, names: list[str]) -> np.ndarray:
    """d metric / d each variable (0 where the gradient gave none: a metric no variable moves)."""
    row = gradient.get(metric) or {}
    return np.array([float(row.get(n) or 0.0) for n in names])


def _black_box_base() -> type:
    from rbfopt import RbfoptBlackBox

    return RbfoptBlackBox  # type: ignore[no-any-return]


class _BlackBox(_black_box_base()):  # type: ignore[misc]
    """RBFOpt's black box: bounds and types, and ``evaluate`` set at run time (not pickled)."""

    def __init__(self, names: list[str], bounds: dict[str, tuple[float, float, bool]]) -> None:
        self.names = names
        self.lower = np.array([bounds[n][0] for n in names], dtype=float)
        self.upper = np.array([bounds[n][1] for n in names], dtype=float)
        self.types = np.array(["I" if bounds[n][2] else "R" for n in names])
        self.fn: Evaluate | None = None
        self.count = 0

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "fn"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.fn = None

    def point(self, x: np.ndarray) -> Point:
        return {n: (int(round(v)) if t == "I" else float(v)) for n, v, t in zip(self.names, x, self.types,
                                                                                  strict=True)}

    # the RbfoptBlackBox interface
    def get_dimension(self) -> int:
        return len(self.names)

    def get_var_lower(self) -> np.ndarray:
        return self.lower

    def get_var_upper(self) -> np.ndarray:
        return self.upper

    def get_var_type(self) -> np.ndarray:
        return self.types

    def evaluate(self, x: np.ndarray) -> float:
        assert self.fn is not None
        self.count += 1
        return float(self.fn([self.point(x)])[0])

    def evaluate_noisy(self, x: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def has_evaluate_noisy(self) -> bool:
        return False


def _dumps(alg: object) -> bytes:
    alg.random_state = np.random.get_state()  # type: ignore[attr-defined]  # noqa: NPY002 - RBFOpt's global RNG
    stream = alg.output_stream  # type: ignore[attr-defined]
    alg.output_stream = None  # type: ignore[attr-defined]
    try:
        return pickle.dumps(alg, pickle.HIGHEST_PROTOCOL)
    finally:
        alg.output_stream = stream  # type: ignore[attr-defined]


def _rbfopt(spec: CampaignSpec, names: list[str], bounds: dict[str, tuple[float, float, bool]],
            integer: frozenset[str], evaluate: Evaluate, state: bytes | None,
            on_state: Callable[[bytes], None] | None, known: list[tuple[Point, float]],
            target: float | None) -> SearchResult:
    import rbfopt

    n = len(names)
    n_init = min(spec.budget, 2 * n + 1)
    if state is not None:
        alg = pickle.loads(state)
        np.random.set_state(alg.random_state)  # noqa: NPY002 - RBFOpt draws from numpy's global RNG
        bb = alg.bb
    else:
        init = sample({k: (lo, hi) for k, (lo, hi, _) in bounds.items()}, method="lhs", n=n_init, seed=spec.seed,
                      integer=integer)
        values = _evaluate_all(init, evaluate, spec.parallelism)
        pos = [[p[k] for k in names] for p, _ in known] + [[p[k] for k in names] for p in init]
        val = [v for _, v in known] + values
        bb = _BlackBox(names, bounds)
        stop = {} if target is None else {"target_objval": target, "eps_opt": 0.0}
        settings = rbfopt.RbfoptSettings(
            max_evaluations=max(1, spec.budget - n_init), max_iterations=100 * spec.budget,
            algorithm="MSRSM", global_search_method="genetic", do_local_search=False,
            rand_seed=spec.seed, print_solver_output=False, **stop)
        np.random.seed(spec.seed)  # noqa: NPY002 - RBFOpt draws from numpy's global RNG
        alg = rbfopt.RbfoptAlgorithm(settings, bb, init_node_pos=np.array(pos, dtype=float),
                                     init_node_val=np.array(val, dtype=float), do_init_strategy=False)
        bb.count = n_init
    alg.set_output_stream(io.StringIO())
    bb.fn = evaluate
    if on_state is not None:
        on_state(_dumps(alg))
    stopped = "budget"
    while bb.count < spec.budget:
        before = (alg.itercount, alg.evalcount)
        alg.optimize(pause_after_iters=1)
        if on_state is not None:
            on_state(_dumps(alg))
        if target is not None and alg.fbest <= target:
            stopped = "target"
            break
        if (alg.itercount, alg.evalcount) == before:  # RBFOpt's own stopping rule (gap, cycles, space)
            stopped = "converged"
            break
    best = bb.point(np.asarray(alg.all_node_pos[alg.fbest_index]))
    return SearchResult(float(alg.fbest), best, bb.count, stopped)


def local_evaluator(spec: CampaignSpec, base: dict, record: list[tuple[Point, float, dict | None]] | None = None,
                    ) -> Evaluate:
    """Evaluate points in this process (benchmarks; fabrication-only objectives): each point
    overrides the base design's parameters; a point that is not a valid design scores FAILED."""
    from pydantic import ValidationError

    from core.explore.objective import FAILED, apply_point, needs_form, score
    from core.shell.design import Design
    from core.shell.evaluation import Compute, evaluate

    compute = Compute.FORM if needs_form(spec) else Compute.FABRICATION

    def run(points: list[Point]) -> list[float]:
        out = []
        for p in points:
            try:
                design = Design(**apply_point(base, p))
            except (ValidationError, ValueError):
                value, metrics = FAILED, None
            else:
                metrics = dict(evaluate(design, compute=compute).metrics)
                value = score(spec, metrics, design.machine.bed_width)[0]
            if record is not None:
                record.append((p, value, metrics))
            out.append(value)
        return out

    return run


def local_differentiator(spec: CampaignSpec, base: dict, record: list[tuple[Point, float]] | None = None
                         ) -> Differentiate:
    """Evaluate and differentiate points in this process (tests, benchmarks), as a worker does: the metrics (to the
    structure stage when the design asks for it) and their gradients with respect to the variables
    (``core.explore.structure_gradients.metric_gradients``); a point that is not a valid design, or whose form has no
    gradient, answers its score without one."""
    from pydantic import ValidationError

    from core.explore.objective import apply_point, invalid_score, score
    from core.explore.structure_gradients import metric_gradients
    from core.shell.design import Design
    from core.shell.evaluation import Compute, evaluate

    names = list(spec.bounds())

    def run(point: Point) -> tuple[float, Mapping[str, Any] | None, Mapping[str, Mapping[str, float]] | None]:
        try:
            design = Design(**apply_point(base, point))
        except (ValidationError, ValueError):
            out: tuple[float, Any, Any] = (invalid_score(spec, point), None, None)
        else:
            ev = evaluate(design, compute=Compute.wanted_by(design))
            value = score(spec, ev.metrics, design.machine.bed_width)[0]
            found = metric_gradients(design, names, ev)
            out = (value, ev.metrics, None if "error" in found else found["gradient"])
        if record is not None:
            record.append((point, out[0]))
        return out

    return run
