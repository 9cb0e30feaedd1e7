"""Gradients of a form-found shell's metrics with respect to its continuous design parameters (issue 36, item 2).

At the form ``x`` the residual of the network the form was found on vanishes: ``R(x(p), p) = 0``. Differentiated,
``K dx/dp = dR/dp`` with ``K = -dR/dx`` the tangent stiffness over the moving degrees of freedom: the form's
sensitivity to one parameter is one more solve with the tangent at the form (forward mode: one solve a parameter,
where the adjoint ``K lambda = dm/dx`` would be one a metric; a design has fewer varied parameters than metrics).
The model builder (pattern, cable net, model: lengths, stiffnesses, loads, the feet's places) is differentiated by
central differences at the fixed form, and so are the metrics' own formulas, at the form moved along ``dx/dp``:
finite differences for the builder and the scoring, never for the solve.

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
from core.explore.objective import apply_point, bounds_of, point_of
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.evaluation import DEFAULT_SOLVER, Evaluation, evaluate
from core.shell.metrics import shape_metrics
from core.shell.model import ShellModel, build_model
from core.shell.pattern import strut_pattern
from core.types import FloatNx3

__all__ = ["GRADIENT_SOLVER", "Gradients", "NotDifferentiable", "differentiable_metrics", "gradients"]

RELATIVE_STEP = 1e-4
"""Central-difference step of the builder and the metrics, relative to the parameter (absolute where it is 0). Their
truncation error is of its square (1e-8: builder and formulas are smooth); their round-off is a stiff member's: a
tube's force (EA about 1e7 N at strains of 1e-6) is good to 1e-16 EA, and at a step of 1e-6 its derivative moved by
5e-3 between steps (measured on the weightless pavilion's strut compression), at 1e-4 by less than 1e-5."""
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

    @property
    def differentiable(self) -> bool:
        return not self.kinks

    def as_json(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "metrics": self.metrics, "gradient": self.gradient,
                "differentiable": self.differentiable, "kinks": self.kinks, "solves": self.solves}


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
    return (a.n_nodes == b.n_nodes and a.n_members == b.n_members and np.array_equal(a.edges, b.edges)
            and np.array_equal(a.free, b.free) and len(a.membranes) == len(b.membranes)
            and len(a.hinges) == len(b.hinges))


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
    """d metric / d parameter for ``parameters`` (design fields as a campaign names them: ``stretch``,
    ``wale_strut_lengths[0]``, ``knit.wale_t100``) and ``metrics`` (default: every continuous metric of the form),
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
    fixed = ~net.free
    solve = _tangent_solver(asm, data)
    gradient: dict[str, dict[str, float]] = {m: {} for m in names}
    form: dict[str, FloatNx3] = {}
    for p in parameters:
        lo, hi, _ = bounds[p]
        value = float(values[p])
        h = relative_step * (abs(value) or 1.0)
        up, down = min(value + h, hi), max(value - h, lo)
        plus, minus = _build(apply_point(params, {p: up})), _build(apply_point(params, {p: down}))
        if not (_same_topology(net, plus.network) and _same_topology(net, minus.network)):
            raise NotDifferentiable(f"{p} changes the network's topology at {value:g}: no derivative")
        width = up - down
        xp, xm = x.copy(), x.copy()
        xp[fixed], xm[fixed] = plus.network.nodes[fixed], minus.network.nodes[fixed]
        dr = (residual(plus.network, xp)[0] - residual(minus.network, xm)[0]).reshape(-1) / width
        dx = np.zeros(act.size)
        dx[fixed.reshape(-1)] = ((plus.network.nodes - minus.network.nodes)[fixed]) / width
        dx[act] = solve(dr[act])  # the supports' moves are in dr, the residual at the moved supports
        move = dx.reshape(-1, 3)
        form[p] = move
        up_m = _metrics_at(plus, ev, x + (up - value) * move, names)
        down_m = _metrics_at(minus, ev, x + (down - value) * move, names)
        for m, d in zip(names, (up_m - down_m) / width, strict=True):
            gradient[m][p] = float(d)
    scored: dict[str, Any] = dict(ev.metrics)
    return Gradients(parameters={p: float(values[p]) for p in parameters},
                     metrics={m: float(scored[m]) for m in names if isinstance(scored.get(m), int | float)},
                     gradient=gradient, form=form, kinks=_kinks(net, x, r), solves=len(parameters))


def _tangent_solver(asm: Assembler, data: np.ndarray) -> Any:
    """Solves with the tangent ``data`` on ``asm``: one LDL^T factorization, its solves after; a pivoting LU when
    LDL^T without pivoting breaks down (an indefinite tangent: the form is not stable, its gradient still
    defined while the tangent is not singular)."""
    linear = SymmetricSolver()
    lu: list[Any] = []

    def solve(rhs: np.ndarray) -> np.ndarray:
        if not lu:
            out = linear.resolve(rhs)
            if out is None:
                out = linear.solve(asm.matrix(data), rhs, asm.key, asm)
                if linear.resolve(rhs) is not None:
                    return np.asarray(out)
                lu.append(spla.splu(asm.full(data).tocsc()))
            else:
                return out
        return np.asarray(lu[0].solve(rhs))

    return solve
