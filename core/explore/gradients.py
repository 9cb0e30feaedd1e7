"""Gradients of a form-found shell's metrics with respect to its continuous design parameters (issue 36, item 2).

At the form ``x`` the residual of the network the form was found on vanishes: ``R(x(p), p) = 0``. Differentiated,
``K dx/dp = dR/dp`` with ``K = -dR/dx`` the tangent stiffness over the moving degrees of freedom: the form's
sensitivity to one parameter is one more solve with the tangent at the form (forward mode: one solve a parameter,
where the adjoint ``K lambda = dm/dx`` would be one a metric; a design has fewer varied parameters than metrics).
The model builder (pattern, cable net, model: lengths, stiffnesses, loads, the feet's places) is differentiated by
central differences at the fixed form, and so are the metrics' own formulas, at the form moved along ``dx/dp``
(two steps, extrapolated: :data:`RELATIVE_STEP`): finite differences for the builder and the scoring, never for the
solve.

A metric is not differentiable where the active set changes under an infinitesimal move: a cable at the kink of its
tension-only law, a node touching the floor with no reaction. Those are reported (``Gradients.kinks``), and the
gradient there is the one-sided one of the present active set.

Available where the form is one equilibrium of a network built from the design alone: the linear model, the
physical model weightless or on its feet along gravity without sockets, at level 0 or a resolution level. Not yet
through crossing contact (its contacts' active set), a table, or sockets set in a weightless form before gravity
(the final network then depends on an earlier form: a chain of adjoints); those raise :class:`NotDifferentiable`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.sparse.linalg as spla

from core.engine.linsolve import SymmetricSolver
from core.engine.mechanics import residual
from core.engine.network import Network
from core.engine.solver import SolverOptions
from core.engine.tangent import Assembler, active_mask, residual_norms
from core.explore.objective import ZONED, apply_point, bounds_of, point_of
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.evaluation import DEFAULT_SOLVER, Evaluation, evaluate
from core.shell.metrics import shape_metrics
from core.shell.model import ShellModel, build_model
from core.shell.pattern import strut_pattern
from core.types import FloatNx3

__all__ = ["GRADIENT_SOLVER", "Gradients", "NotDifferentiable", "differentiable_metrics", "gradients"]

RELATIVE_STEP = 1e-4
"""Central-difference step of the builder and the metrics, relative to the parameter (absolute where it is 0), taken
at it and at half of it and extrapolated (Richardson): the truncation error is of its fourth power. Their round-off
is a stiff member's: a tube's force (EA about 1e7 N at strains of 1e-6) is good to 1e-16 EA, and at a step of 1e-6
its derivative moved by 5e-3 between steps (measured on the weightless pavilion's strut compression), at 1e-4 by
less than 1e-5. The plain central difference at 1e-4 was 2e-5 off on the overhang's derivative with respect to a
gradation coefficient (at 0: an absolute step)."""
SOLVE = frozenset({"residual_rel", "residual_abs", "solve_ms", "min_stiffness_eigenvalue"})
"""Metrics of the solve, not of the form: not differentiated."""
KINK_STRAIN = 1e-9
"""A cable whose strain is within this of zero sits on the kink of its tension-only law."""
EQUILIBRIUM = 1e-6
"""The form must be an equilibrium of the rebuilt network to this relative residual, or no gradient is given."""
GRADIENT_SOLVER = replace(DEFAULT_SOLVER, tolerance=1e-10)
"""The form to 1e-10: a gradient is that of the equilibrium, and a form off it by the tolerance is off by that
over the tangent's smallest eigenvalue."""


class NotDifferentiable(ValueError):
    """No gradient of this design's metrics (why, in the message)."""


@dataclass(frozen=True)
class Gradients:
    """The metrics of a form and their derivatives with respect to the parameters."""

    parameters: dict[str, float]
    """Each parameter's value."""
    metrics: dict[str, float]
    """Each differentiated metric's value at the form."""
    gradient: dict[str, dict[str, float]]
    """d metric / d parameter, metric by metric: ``gradient[metric][parameter]``, in the metric's unit over the
    parameter's."""
    form: dict[str, FloatNx3] = field(repr=False)
    """dx / d parameter at every node, m over the parameter's unit."""
    kinks: list[str] = field(default_factory=list)
    """Where the active set is at a switch: the gradient there is one-sided (empty: differentiable)."""
    solves: int = 0
    """Solves with the tangent at the form (one factorization)."""
    accuracy: float = 0.0
    """The expected relative accuracy of the form's sensitivities: the builder's differences are good to about
    :data:`ROUND_OFF_FORCES` of the network's forces over the step (:data:`RELATIVE_STEP`), and the solve multiplies
    that by the tangent's condition (its largest diagonal entry over its smallest eigenvalue). The linear pavilion:
    5e-7 (measured against whole evaluations: up to 2.8e-7). A weightless physical shell, whose slack knit floats
    beside tubes of EA 1e7 N, has a condition of 3e8: 1.5e-3 (measured: 2e-4 to 1.7e-3). NaN when the smallest
    eigenvalue is not known (no stability verdict)."""

    @property
    def differentiable(self) -> bool:
        return not self.kinks

    def as_json(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "metrics": self.metrics, "gradient": self.gradient,
                "differentiable": self.differentiable, "kinks": self.kinks, "solves": self.solves,
                "accuracy": self.accuracy}


def differentiable_metrics(metrics: Mapping[str, Any]) -> list[str]:
    """The metrics of a score card that take continuous values (floats, not counts, flags or text)."""
    return sorted(k for k, v in metrics.items() if isinstance(v, float) and math.isfinite(v) and k not in SOLVE)


@dataclass(frozen=True)
class _Built:
    """What the builder makes of one parameter point: the network the form is an equilibrium of, and the pieces
    the metrics read."""

    design: Design
    model: ShellModel
    network: Network
    pattern: Any
    net: Any


def _gravity(design: Design) -> bool:
    return design.membrane_model == "physical" and design.weighted and design.feet != "none"


def _final_network(design: Design, model: ShellModel) -> Network:
    """The network whose equilibrium the evaluation's form is."""
    if design.feet == "table":
        raise NotDifferentiable("feet 'table': the piece is form-found free, then laid on its table (two stages)")
    if design.crossing_contact:
        raise NotDifferentiable("crossing contact: gradients through the contacts' active set are not built yet")
    if _gravity(design):
        if model.n_anchors:
            raise NotDifferentiable("socketed feet along gravity: the sockets are set in the weightless form, so "
                                    "the standing form's network depends on an earlier form (not built yet)")
        return model.network
    return model.pinned


def _build(params: Mapping[str, Any]) -> _Built:
    design = Design(**params)
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    model = build_model(pattern, net, design)
    return _Built(design, model, _final_network(design, model), pattern, net)


def _same_topology(a: Network, b: Network) -> bool:
    """The same elements on the same nodes: members in order (their forces are read by index), triangles as a set
    (the triangulation may list and turn them otherwise for a nearby outline: the residual does not change with
    that; a Delaunay flip of two triangles, which keeps their count, does)."""
    return (a.n_nodes == b.n_nodes and np.array_equal(a.edges, b.edges) and np.array_equal(a.free, b.free)
            and np.array_equal(_triangle_set(a.membranes), _triangle_set(b.membranes))
            and np.array_equal(a.hinges, b.hinges) and np.array_equal(a.folds, b.folds)
            and np.array_equal(a.contacts, b.contacts))


def _triangle_set(tri: np.ndarray) -> np.ndarray:
    corners = np.sort(tri, axis=1)
    return corners[np.lexsort(corners.T[::-1])]


def _metrics_at(built: _Built, base: Evaluation, x: FloatNx3, names: Sequence[str]) -> FloatNx3:
    """The metrics ``names`` of the form ``x`` on ``built``: the form's from its formulas, the pattern's and the
    fabrication's (which no form moves) from that stage's evaluation."""
    assert base.result is not None
    _, lengths, forces = residual(built.network, x)
    result = replace(base.result, nodes=built.model.seat(x), forces=forces, lengths=lengths)
    out: dict[str, Any] = dict(shape_metrics(built.design, built.pattern, built.net, built.model, result))
    if any(n not in out for n in names):
        out = {**evaluate(built.design, compute="fabrication").metrics, **out}
    return np.array([float(out.get(n, math.nan)) if isinstance(out.get(n), int | float) else math.nan
                     for n in names])


def _kinks(net: Network, x: FloatNx3, r: FloatNx3) -> list[str]:
    out = []
    cables = np.flatnonzero(net.is_cable)
    if cables.size:
        length = np.linalg.norm(x[net.edges[cables, 1]] - x[net.edges[cables, 0]], axis=1)
        strain = length / net.rest_length[cables] - 1.0
        at = int(np.count_nonzero(np.abs(strain) <= KINK_STRAIN))
        if at:
            out.append(f"{at} cables at the kink of the tension-only law (|strain| <= {KINK_STRAIN:g})")
    if net.ground:
        scale = max(float(np.abs(r).max(initial=0.0)), 1.0)
        touching = net.free[:, 2] & (x[:, 2] <= 0.0) & (np.abs(r[:, 2]) <= 1e-9 * scale)
        if touching.any():
            out.append(f"{int(touching.sum())} nodes touch the floor with no reaction")
    return out


def gradients(design: Design | Mapping[str, Any], parameters: Sequence[str], *,
              metrics: Sequence[str] | None = None, solver: SolverOptions = GRADIENT_SOLVER,
              relative_step: float = RELATIVE_STEP, evaluation: Evaluation | None = None) -> Gradients:
    """d metric / d parameter for ``parameters`` (design fields as a campaign names them: ``course_stretch``,
    ``wale_strut_lengths[0]``, ``knit.plies``) and ``metrics`` (default: every continuous metric of the form),
    at the form ``evaluation`` found (default: one evaluated here to ``solver``'s tolerance).

    Raises :class:`NotDifferentiable` when the form did not converge, its strategy has no gradient yet, or a
    parameter changes the network's topology; KeyError for a name that is no numeric design field."""
    params = design.model_dump() if isinstance(design, Design) else dict(design)
    base_design = Design(**params)
    bounds = {p: bounds_of(p) for p in parameters}
    values = point_of(params, list(parameters))
    if values is None:
        missing = [p for p in parameters if point_of(params, [p]) is None]
        raise KeyError(f"no value for {', '.join(missing)} in the design")
    for p, (_, _, integer) in bounds.items():
        if integer:
            raise NotDifferentiable(f"{p} is an integer parameter: no derivative")
        zoned = ZONED.match(p)
        if zoned and zoned.group(2) in ("start", "end"):
            raise NotDifferentiable(f"{p} moves whole triangles and courses from one knit to another: the form is "
                                    f"piecewise constant in it, no derivative")
    base = _build(params)
    ev = evaluation if evaluation is not None else evaluate(base_design, compute="form", solver=solver)
    if ev.result is None or not ev.result.converged:
        raise NotDifferentiable(f"the form did not converge ({ev.metrics.get('status', 'no form')}): no gradient")
    net = base.network
    x = np.array(ev.result.nodes, dtype=float)
    rel = residual_norms(net, x)[1]
    if not rel <= EQUILIBRIUM:
        raise NotDifferentiable(f"the form is no equilibrium of the design's network (relative residual {rel:.1e})")
    names = list(metrics) if metrics is not None else differentiable_metrics(ev.metrics)
    r = residual(net, x)[0]
    act = active_mask(net, x, r).reshape(-1)
    index = np.full(act.size, -1, dtype=np.int64)
    index[act] = np.arange(int(act.sum()))
    asm = Assembler(net, index)
    _, _, data = asm.upper(x)
    at = _AtForm(params, ev, base, x, act, _tangent_solver(asm, data), names)
    gradient: dict[str, dict[str, float]] = {m: {} for m in names}
    form: dict[str, FloatNx3] = {}
    kinks = _kinks(net, x, r)
    for p in parameters:
        form[p], slopes = at.derivative(p, float(values[p]), bounds[p][:2], relative_step, kinks)
        for m, d in zip(names, slopes, strict=True):
            gradient[m][p] = d
    scored: dict[str, Any] = dict(ev.metrics)
    return Gradients(parameters={p: float(values[p]) for p in parameters},
                     metrics={m: float(scored[m]) for m in names if isinstance(scored.get(m), int | float)},
                     gradient=gradient, form=form, kinks=kinks, solves=len(parameters),
                     accuracy=_accuracy(ev, float(np.max(np.abs(data[asm.diag_pos]), initial=0.0)), relative_step))


@dataclass
class _AtForm:
    """The form and what differentiating at it needs: the design's parameters and evaluation, the built network,
    the active dofs and the tangent's solves."""

    params: dict[str, Any]
    ev: Evaluation
    base: _Built
    x: FloatNx3
    act: np.ndarray
    solve: Any
    names: list[str]
    base_values: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.base_values = _metrics_at(self.base, self.ev, self.x, self.names)

    def derivative(self, p: str, value: float, bounds: tuple[float, float], relative_step: float, kinks: list[str]
                   ) -> tuple[FloatNx3, list[float]]:
        """(dx/dp at every node, d metric/dp for each metric) by the builder's differences at h and h / 2,
        extrapolated (Richardson: the error of h^4, not h^2); one-sided at a bound, at h alone. What is not smooth
        within the step is named in ``kinks``."""
        lo, hi = bounds
        net, x, fixed = self.base.network, self.x, ~self.base.network.free
        h = relative_step * (abs(value) or 1.0)
        sides = []
        for step in ((h, 0.5 * h) if value - h >= lo and value + h <= hi else (h,)):
            up, down = min(value + step, hi), max(value - step, lo)
            plus, minus = _build(apply_point(self.params, {p: up})), _build(apply_point(self.params, {p: down}))
            if not (_same_topology(net, plus.network) and _same_topology(net, minus.network)):
                raise NotDifferentiable(f"{p} changes the network's topology at {value:g}: no derivative")
            sides.append((up, down, plus, minus))
        drs, supports = [], []
        for up, down, plus, minus in sides:
            xp, xm = x.copy(), x.copy()
            xp[fixed], xm[fixed] = plus.network.nodes[fixed], minus.network.nodes[fixed]
            drs.append((residual(plus.network, xp)[0] - residual(minus.network, xm)[0]).reshape(-1) / (up - down))
            supports.append(((plus.network.nodes - minus.network.nodes)[fixed]) / (up - down))
        dr, smooth = _extrapolated(np.array(drs))
        if not smooth:
            kinks.append(f"{p}: the network's residual is not smooth within the step (a fibre or cable at the kink "
                         "of its law): the half step's difference, one-sided in effect")
        dx = np.zeros(self.act.size)
        dx[fixed.reshape(-1)] = _extrapolated(np.array(supports))[0]
        dx[self.act] = self.solve(dr[self.act])  # the supports' moves are in dr, the residual at the moved supports
        move = dx.reshape(-1, 3)
        slopes = [(_metrics_at(plus, self.ev, x + (up - value) * move, self.names)
                   - _metrics_at(minus, self.ev, x + (down - value) * move, self.names)) / (up - down)
                  for up, down, plus, minus in sides]
        out = []
        for k, m in enumerate(self.names):
            floor = ROUNDOFF * abs(float(np.nan_to_num(self.base_values[k]))) / (abs(value) or 1.0)
            d, smooth = _extrapolated(np.array([s[k:k + 1] for s in slopes]), floor)
            if not smooth:
                kinks.append(f"{m} is not smooth in {p} within the step (a maximum or a section changing hands)")
            out.append(float(d[0]))
        return move, out


ROUNDOFF = 1e-6
"""A metric's derivative below this fraction of the metric over the parameter is round-off for the smoothness check."""
SMOOTH = 1e-3
"""Two central differences, at a step and at half of it, that differ by more than this fraction of the larger are
not of a smooth function (a smooth one's differ by 3/4 of the truncation error, about 1e-8 here)."""


def _extrapolated(d: np.ndarray, floor: float = 0.0) -> tuple[np.ndarray, bool]:
    """Richardson's extrapolation of central differences at h and h / 2 (rows), ``(4 d_half - d) / 3``, and whether
    they agreed (:data:`SMOOTH`, of the larger or of ``floor``: a derivative that is zero but for round-off is
    smooth); where they did not, the half step's. One row: itself."""
    if len(d) == 1:
        return d[0], True
    scale = max(float(np.max(np.abs(d[1]), initial=0.0)), float(np.max(np.abs(d[0]), initial=0.0)), floor)
    if float(np.max(np.abs(d[0] - d[1]), initial=0.0)) > SMOOTH * scale:
        return d[1], False
    return (4.0 * d[1] - d[0]) / 3.0, True


ROUND_OFF_FORCES = 1e-15
"""The relative round-off of a network's residual difference (ten times the unit round-off: the members' forces are
sums, and the extrapolation weighs two differences)."""


def _accuracy(ev: Evaluation, scale: float, step: float) -> float:
    """See :attr:`Gradients.accuracy`."""
    assert ev.result is not None
    smallest = ev.result.min_stiffness_eigenvalue
    if smallest is None or not math.isfinite(smallest) or smallest <= 0.0:
        return math.nan
    return max(scale / smallest, 1.0) * ROUND_OFF_FORCES / step


def _tangent_solver(asm: Assembler, data: np.ndarray) -> Any:
    """Solves with the tangent ``data`` on ``asm``: one LDL^T factorization, its solves after; a pivoting LU when
    LDL^T without pivoting breaks down (an indefinite tangent: the form is not stable, its gradient still
    defined while the tangent is not singular)."""
    linear = SymmetricSolver()
    lu: list[Any] = []

    def solve(rhs: np.ndarray) -> np.ndarray:
        if not lu:
            out = linear.resolve(rhs)
            if out is not None:
                return out
            out = linear.solve(asm.matrix(data), rhs, asm.key, asm)
            if linear.factored and out is not None:
                return np.asarray(out)
            lu.append(spla.splu(asm.full(data).tocsc()))
        return np.asarray(lu[0].solve(rhs))

    return solve
