"""Gradients of the structure stage's demands (utilizations, displacement) with respect to the design's continuous
parameters (issue 36, item 2): a chain of equilibria.

Each load case that stands is an equilibrium of its own, ``R_c(x_c(p), p) = 0``: the design's network with the
case's loads (the factored dead load of the model's masses, the visitor's push, the apex load). Differentiated,
``K_c dx_c/dp = dR_c/dp``, one solve with the case's tangent a parameter, as for the form
(:mod:`core.explore.gradients`); the builder's ``dR_c/dp`` and the checks' formulas (the struts' buckling and
crushing capacities, the knit's strength, the pockets') are differenced centrally at the case's state, at two steps
extrapolated. The form enters through the displacement (measured from it), moved along its own ``dx/dp``.

A demand that is the largest over the standing cases is differentiated in the case that holds it; a tie between
cases (within :data:`TIE`) is reported in ``kinks``. The wind case's pressure follows its deformed surface in the
evaluation, settled to ``WIND_SETTLED`` (1e-3): here it is held at its settled values (the follower's stiffness left
out), so a wind case's derivatives are good to about that; ``kinks`` says so when the wind case holds a demand. A
case that does not stand gives no demand, here as in the evaluation. Where :func:`core.explore.gradients.gradients`
has no gradient (crossing contact, a table, sockets along gravity), neither has this.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.engine.mechanics import residual
from core.engine.network import Network
from core.engine.tangent import Assembler, active_mask, residual_norms
from core.explore.gradients import (
    EQUILIBRIUM,
    GRADIENT_SOLVER,
    RELATIVE_STEP,
    Gradients,
    NotDifferentiable,
    _build,
    _Built,
    _extrapolated,
    _same_topology,
    _tangent_solver,
    gradients,
)
from core.explore.objective import apply_point, bounds_of, point_of
from core.shell.design import Design
from core.shell.evaluation import Evaluation, evaluate
from core.shell.structure import LoadCase, _Checks, _push_node
from core.types import GRAVITY, FloatNx3

__all__ = ["DEMANDS", "StructureGradients", "metric_gradients", "structure_gradients"]

DEMANDS = ("max_strut_utilization", "max_membrane_utilization", "max_pocket_utilization", "max_displacement")
"""The structure stage's continuous demands differentiated by default."""
TIE = 1e-6
"""Two cases whose demands are within this share of each other tie for the largest: the derivative is one-sided."""


@dataclass(frozen=True)
class StructureGradients:
    parameters: dict[str, float]
    metrics: dict[str, float]
    """Each demand's value: the largest over the standing cases."""
    gradient: dict[str, dict[str, float]]
    """d demand / d parameter: ``gradient[demand][parameter]``."""
    holder: dict[str, str]
    """The case that holds each demand."""
    kinks: list[str] = field(default_factory=list)
    solves: int = 0

    def as_json(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "metrics": self.metrics, "gradient": self.gradient,
                "holder": self.holder, "kinks": self.kinks, "solves": self.solves}


def _case_loads(name: str, built: _Built, case: LoadCase, base: _Built, x0: FloatNx3) -> FloatNx3:
    """The loads of case ``name`` on ``built`` (its masses, its design's factors and loads), with the push's node
    and the apex's node of the base form ``x0`` (discrete: they do not move with the parameter)."""
    design, model = built.design, built.model
    mass = model.node_mass if model.node_mass is not None else np.zeros(len(x0))
    weight = np.zeros_like(x0)
    weight[:, 2] = -GRAVITY * mass
    g, q = design.safety.permanent, design.safety.variable
    if name == "self_weight":
        loads = g * weight
    elif name == "wind":  # the settled pressure held, the dead load of this side
        assert case.applied is not None and base.model.node_mass is not None
        base_weight = np.zeros_like(x0)
        base_weight[:, 2] = -GRAVITY * base.model.node_mass
        loads = case.applied - np.where(base.model.network.free, base_weight, 0.0) + weight
    elif name == "visitor_push":
        node, inward = _push_node(x0, base.pattern, base.net)
        loads = g * weight
        loads[node] += q * design.loads.visitor_push * inward
    elif name == "apex_load":
        loads = g * weight
        loads[int(np.argmax(x0[:, 2]))] += np.array([0.0, 0.0, -q * design.loads.apex_load])
    else:
        raise NotDifferentiable(f"load case {name!r}: no gradient")
    return np.where(model.network.free, loads, 0.0)


def _case_network(name: str, built: _Built, start: FloatNx3, case: LoadCase, base: _Built, x0: FloatNx3) -> Network:
    """Case ``name``'s network on ``built``, its nodes at ``start`` (its supports where ``built`` has them)."""
    return built.model.network.at(start).with_loads(_case_loads(name, built, case, base, x0))


def structure_gradients(design: Design | Mapping[str, Any], parameters: Sequence[str], *,
                        demands: Sequence[str] = DEMANDS, evaluation: Evaluation | None = None,
                        relative_step: float = RELATIVE_STEP, form: Gradients | None = None) -> StructureGradients:
    """d demand / d parameter for the structure stage's ``demands`` (see the module), at the evaluation's load
    cases (default: one evaluated here, to the structure stage, its form to 1e-10). ``form``: the form's gradients
    with respect to the same parameters at the same evaluation, when the caller has them."""
    params = design.model_dump() if isinstance(design, Design) else dict(design)
    base_design = Design(**params)
    ev = evaluation if evaluation is not None else evaluate(base_design, compute="structure", solver=GRADIENT_SOLVER)
    if ev.structure is None or ev.result is None:
        raise NotDifferentiable("no structure stage in the evaluation (compute it: compute='structure')")
    standing = [c for c in ev.structure.cases if c.stands]
    if not standing:
        raise NotDifferentiable("no load case stands: the structure stage gives no demand")
    if form is None or set(form.form) != set(parameters):
        form = gradients(params, parameters, metrics=[], evaluation=ev)  # the form's dx/dp (and the same gates)
    base = _build(params)
    x0 = np.array(ev.result.nodes, dtype=float)
    values = point_of(params, list(parameters)) or {}
    cases = [_AtCase(c, _case_network(c.name, base, x0, c, base, x0)) for c in standing]
    kinks = list(form.kinks)
    slopes: dict[str, dict[str, list[float]]] = {p: {} for p in parameters}
    for p in parameters:
        value = float(values[p])
        lo, hi, _ = bounds_of(p)
        h = relative_step * (abs(value) or 1.0)
        sides = []
        for step in ((h, 0.5 * h) if value - h >= lo and value + h <= hi else (h,)):
            up, down = min(value + step, hi), max(value - step, lo)
            plus, minus = _build(apply_point(params, {p: up})), _build(apply_point(params, {p: down}))
            if not (_same_topology(base.model.network, plus.model.network)
                    and _same_topology(base.model.network, minus.model.network)):
                raise NotDifferentiable(f"{p} changes the network's topology at {value:g}: no derivative")
            sides.append((up, down, plus, minus))
        checks = {id(b): _Checks(b.design, b.pattern, b.net, b.model) for _, _, *built in sides for b in built}
        for case in cases:
            slopes[p][case.case.name] = case.derivative(p, value, sides, x0, form.form[p], ev, base, demands, kinks,
                                                        checks)
    gradient: dict[str, dict[str, float]] = {m: {} for m in demands}
    holder: dict[str, str] = {}
    metrics: dict[str, float] = {}
    for k, m in enumerate(demands):
        held = [(float(c.case.demands()[m]), c.case.name) for c in cases]
        top, name = max(held)
        metrics[m], holder[m] = top, name
        if sum(1 for v, _ in held if v >= top - TIE * max(abs(top), 1e-300)) > 1:
            kinks.append(f"{m}: cases tie for the largest ({', '.join(n for v, n in held if v >= top * (1 - TIE))})")
        if name == "wind":
            kinks.append(f"{m}: held by the wind case, whose pressure is held at its settled values (about 1e-3)")
        for p in parameters:
            gradient[m][p] = slopes[p][name][k]
    return StructureGradients(parameters={p: float(values[p]) for p in parameters}, metrics=metrics,
                              gradient=gradient, holder=holder, kinks=kinks,
                              solves=form.solves + len(cases) * len(parameters))


@dataclass
class _AtCase:
    """One standing case: its state, the tangent there and its solves."""

    case: LoadCase
    network: Network
    solve: Any = None
    act: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    def __post_init__(self) -> None:
        x = self.case.nodes
        rel = residual_norms(self.network, x)[1]
        if not rel <= EQUILIBRIUM:
            raise NotDifferentiable(f"load case {self.case.name}: its state is no equilibrium of the design's network "
                                    f"with its loads (relative residual {rel:.1e})")
        r = residual(self.network, x)[0]
        self.act = active_mask(self.network, x, r).reshape(-1)
        index = np.full(self.act.size, -1, dtype=np.int64)
        index[self.act] = np.arange(int(self.act.sum()))
        asm = Assembler(self.network, index)
        _, _, data = asm.upper(x)
        self.solve = _tangent_solver(asm, data)

    def derivative(self, p: str, value: float, sides: list[tuple[float, float, _Built, _Built]], x0: FloatNx3,
                   dform: FloatNx3, ev: Evaluation, base: _Built, demands: Sequence[str], kinks: list[str],
                   checks: dict[int, _Checks]) -> list[float]:
        """d demand / dp of this case for each of ``demands``: its state moved by the solve with its tangent, the
        builder and the checks differenced on each side (``checks``: each side's, by the id of its build, shared
        by the cases)."""
        x, fixed = self.case.nodes, ~self.network.free
        drs, supports, nets = [], [], []
        for up, down, plus, minus in sides:
            pair = []
            for v, built in ((up, plus), (down, minus)):
                start = x0 + (v - value) * dform
                net = _case_network(self.case.name, built, start, self.case, base, x0)
                moved = x.copy()
                moved[fixed] = net.nodes[fixed]
                pair.append((v, built, start, net, moved))
            nets.append(pair)
            (vp, _, _, np_, xp), (vm, _, _, nm, xm) = pair
            drs.append((residual(np_, xp)[0] - residual(nm, xm)[0]).reshape(-1) / (vp - vm))
            supports.append((np_.nodes[fixed] - nm.nodes[fixed]) / (vp - vm))
        dr, smooth = _extrapolated(np.array(drs))
        if not smooth:
            kinks.append(f"{p}, load case {self.case.name}: the residual is not smooth within the step")
        dx = np.zeros(self.act.size)
        dx[fixed.reshape(-1)] = _extrapolated(np.array(supports))[0]
        dx[self.act] = self.solve(dr[self.act])
        move = dx.reshape(-1, 3)
        rows = []
        for pair in nets:
            got = []
            for v, built, start, net, _ in pair:
                state = x + (v - value) * move
                _, lengths, forces = residual(net, state)
                assert ev.result is not None
                result = replace(ev.result, nodes=state, forces=forces, lengths=lengths, stable=True)
                case = checks[id(built)].case(self.case.name, net, start, result)
                got.append(np.array([float(case.demands()[m]) for m in demands]))
            rows.append((got[0] - got[1]) / (pair[0][0] - pair[1][0]))
        d, smooth = _extrapolated(np.array(rows))
        if not smooth:
            kinks.append(f"{p}, load case {self.case.name}: a demand is not smooth within the step (its largest "
                         "element changing hands)")
        return [float(v) for v in d]


def metric_gradients(design: Design, parameters: Sequence[str], ev: Evaluation) -> dict[str, Any]:
    """Every continuous metric's gradient at an evaluation, as one JSON object: the pattern's, the fabrication's and
    the form's (:func:`core.explore.gradients.gradients`), then, where the evaluation ran the structure stage, its
    demands (:func:`structure_gradients`: ``holder`` names the case that holds each, ``structure_error`` says why
    there are none). ``{"parameters", "error"}`` when the form has no gradient."""
    from core.explore.gradients import differentiable_metrics
    from core.shell.scorecard import metrics_of_stage

    names = list(parameters)
    stages = set(metrics_of_stage("pattern", "fabrication", "form"))
    try:
        shape = gradients(design, names, metrics=[m for m in differentiable_metrics(ev.metrics) if m in stages],
                          evaluation=ev)
    except (NotDifferentiable, KeyError) as exc:
        return {"parameters": {n: None for n in names}, "error": str(exc).strip("'\"")}
    out = shape.as_json()
    if ev.structure is not None:
        try:
            found = structure_gradients(design, names, evaluation=ev, form=shape,
                                        demands=[m for m in DEMANDS if isinstance(ev.metrics.get(m), float)])
        except NotDifferentiable as exc:
            out["structure_error"] = str(exc)
        else:
            out["gradient"].update(found.gradient)
            out["metrics"].update(found.metrics)
            out["kinks"] = out["kinks"] + found.kinks
            out["differentiable"] = not out["kinks"]
            out["holder"] = found.holder
    return out
