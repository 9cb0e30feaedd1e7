"""The pipeline front: a design in, a scored shell out, computing only what is asked for.

``compute`` names the last stage needed:

- ``pattern``: the flat strut layout only (no cable net, no solve);
- ``fabrication``: the layout and the knitting checks (no cable net, no solve);
- ``form`` (the default): the cable net, form-finding, the form metrics and the geometric verdict
  (sweeps that only need the shape stop here);
- ``structure``: also the load cases, the structural checks and the structural
  verdict (:mod:`core.shell.structure`); ``feasible`` then requires ``structurally_sound``.

``metrics["stage"]`` records the last stage computed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from core.engine.contact import contact_gradient
from core.engine.newton import newton_polish
from core.engine.solver import SolveResult, SolverOptions, Status, solve, stopped_at
from core.shell.cable_net import CableNet, barycentric, cable_net, locate, resolution_ladder
from core.shell.design import Design
from core.shell.fabrication import Fabrication, fabrication
from core.shell.metrics import form_metrics, knit_tension, richardson
from core.shell.pattern import StrutPattern, strut_pattern
from core.shell.shell import ShellModel, shell_network
from core.shell.structure import Structure, structure
from core.types import FloatArray

__all__ = ["Compute", "Evaluation", "Level", "evaluate", "DEFAULT_SOLVER", "ERROR_METRICS"]

ERROR_METRICS = ("apex_height", "min_opening_height", "footprint_diameter", "overhang_diameter", "curvature_wale",
                 "curvature_course", "max_strut_compression", "max_knit_tension")
"""The metrics a resolution level reports a discretization error for (``<name>_error``)."""

DEFAULT_SOLVER = SolverOptions(tolerance=1e-9, max_seconds=30.0)


class Compute(StrEnum):
    PATTERN = "pattern"
    FABRICATION = "fabrication"
    FORM = "form"
    STRUCTURE = "structure"

    @classmethod
    def wanted_by(cls, design: Design) -> Compute:
        """The last stage the design asks for: the structure when it checks it, else the form."""
        return cls.STRUCTURE if design.checks_structure else cls.FORM


@dataclass(frozen=True, eq=False)
class Level:
    """One resolution level of a multilevel form-finding: its net, model, solve and form metrics."""

    net: CableNet
    model: ShellModel
    result: SolveResult
    metrics: dict[str, Any]


@dataclass(frozen=True, eq=False)
class Evaluation:
    design: Design
    compute: Compute
    pattern: StrutPattern
    fabrication: Fabrication | None = None
    cable_net: CableNet | None = None
    model: ShellModel | None = None
    result: SolveResult | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)
    structure: Structure | None = None
    levels: list[Level] = field(default_factory=list)
    """A resolution level's form: every level it was found through, coarsest first (level 0 first), the
    last the evaluation's own."""

    @property
    def feasible(self) -> bool | None:
        return self.metrics.get("feasible")

    def form_json(self) -> dict[str, Any]:
        """Nodes, struts, cables and forces of the form-found shell."""
        if self.result is None or self.model is None:
            return {}
        x = self.result.nodes
        s = self.model.n_struts
        members = [
            {"i": int(i), "j": int(j), "force": float(f), "rest_length": float(r)}
            for (i, j), f, r in zip(*self.model.drawn_members(self.result.forces), strict=True)
        ]
        return {"nodes": x.tolist(), "struts": members[:s], "cables": members[s:],
                "feet": self.pattern.feet.tolist(), "status": self.result.status.value}


def evaluate(design: Design, *, compute: Compute | str = Compute.FORM,
             solver: SolverOptions = DEFAULT_SOLVER) -> Evaluation:
    compute = Compute(compute)
    pattern = strut_pattern(design)
    metrics: dict[str, Any] = {"n_struts": pattern.n_struts, "n_feet": int(pattern.feet.size),
                               "stage": compute.value}
    if compute is Compute.PATTERN:
        return Evaluation(design, compute, pattern, metrics=metrics)
    fab = fabrication(pattern, design)
    metrics.update(fab.metrics())
    if compute is Compute.FABRICATION:
        return Evaluation(design, compute, pattern, fabrication=fab, metrics=metrics,
                          reasons=list(fab.reasons))
    net = cable_net(pattern, design)
    model = shell_network(pattern, net, design)
    opts = SolverOptions(**{**solver.__dict__, "perturbation": model.perturbation})
    levels: list[Level] = []
    result = _form(design, pattern, net, model, opts, levels)
    metrics.update(_shape_metrics(design, pattern, net, model, result))
    if net.resolution is not None:
        metrics.update(_errors(levels, metrics))
    metrics.update({
        "converged": result.converged, "status": result.status.value, "residual_rel": result.residual_rel,
        "solve_ms": result.solve_ms, "stable": result.stable,
        "min_stiffness_eigenvalue": result.min_stiffness_eigenvalue,
    })
    reasons = []
    if result.status is not Status.CONVERGED:
        reasons.append(f"form-finding: {result.message}")
    if metrics["apex_height"] < design.min_apex_height:
        reasons.append(f"did not rise: apex_height {metrics['apex_height']:.3f} m < min_apex_height "
                       f"{design.min_apex_height:.3f} m")
    if not metrics["above_ground"]:
        reasons.append("below ground: a free node is under z = 0")
    if metrics["min_opening_height"] < design.required_opening_height:
        reasons.append(f"openings too low: min_opening_height {metrics['min_opening_height']:.2f} m < "
                       f"required_opening_height {design.required_opening_height:.2f} m")
    if result.converged and result.stable is None:
        reasons.append("stability not checked: the solver options turned it off")
    elif result.converged and not result.stable:
        reasons.append(f"unstable: smallest tangent stiffness eigenvalue "
                       f"{result.min_stiffness_eigenvalue:.3g} N/m is not positive")
    reasons += fab.reasons
    found = _structure_stage(design, pattern, net, model, result, metrics, reasons) \
        if compute is Compute.STRUCTURE else None
    metrics["feasible"] = not reasons
    for key, value in metrics.items():
        if isinstance(value, float) and not np.isfinite(value):
            metrics[key] = None
    return Evaluation(design, compute, pattern, fabrication=fab, cable_net=net, model=model,
                      result=result, metrics=metrics, reasons=reasons, structure=found, levels=levels)


def _shape_metrics(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel,
                   result: SolveResult) -> dict[str, Any]:
    out = form_metrics(pattern, net, result, model.n_struts, design.hub_radius, design.head_height,
                       model.strut_forces(result.forces), result.forces[model.cables])
    out["membrane_nodes"] = net.n_nodes
    out["membrane_resolution"] = net.resolution
    if model.width is not None:
        out["max_knit_tension"] = knit_tension(result.forces[model.cables], model.width)
    return out


def _errors(levels: list[Level], metrics: dict[str, Any]) -> dict[str, Any]:
    """Each ERROR_METRICS metric's discretization error at the finest level (Richardson extrapolation
    from the three finest resolution levels, see :func:`core.shell.metrics.richardson`), and the
    observed orders."""
    refined = [lv for lv in levels if lv.net.resolution is not None and lv.result.converged]
    out: dict[str, Any] = {}
    orders = {}
    for name in ERROR_METRICS:
        if metrics.get(name) is None:
            continue
        values = [float(lv.metrics[name]) for lv in refined if lv.metrics.get(name) is not None]
        if len(values) < len(refined) or not refined or refined[-1].net is not levels[-1].net:
            continue
        if len(values) == 1 and levels[0].result.converged and levels[0].metrics.get(name) is not None:
            values = [float(levels[0].metrics[name]), *values]  # two levels: the difference is the estimate
        if len(values) < 2:
            continue
        est = richardson(values[-3:], ratio=2.0)
        out[f"{name}_error"] = est.error
        if est.order is not None:
            orders[name] = est.order
    out["resolution_orders"] = orders
    out["resolution_levels"] = [{"membrane_resolution": lv.net.resolution, "membrane_nodes": lv.net.n_nodes,
                                 "status": lv.result.status.value, "solve_ms": lv.result.solve_ms,
                                 **{k: lv.metrics.get(k) for k in ERROR_METRICS}} for lv in levels]
    return out


def interpolate(coarse: CableNet, x: FloatArray, fine: CableNet) -> FloatArray:
    """The fine net's membrane nodes placed on the coarse form ``x`` (its membrane nodes first): each at
    its flat barycentric coordinates in the coarse flat triangle that holds it (the strut ends are
    shared, so they stay where they are)."""
    at = locate(fine.nodes, coarse.nodes, coarse.triangles)
    out = np.zeros((fine.n_nodes, 3))
    ok = at >= 0
    lam = barycentric(fine.nodes[ok], coarse.nodes, coarse.triangles, at[ok])
    corners = coarse.triangles[at[ok]]
    out[ok] = np.einsum("pk,pkj->pj", lam, x[corners])
    if not ok.all():  # cannot happen for nested levels of one membrane; kept finite all the same
        out[~ok, :2] = fine.nodes[~ok]
    return out


def _levels_form(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, opts: SolverOptions,
                 levels: list[Level]) -> SolveResult:
    """Form-find a resolution level through the coarser ones (see :func:`resolution_ladder`): level 0 from
    the flat start, then each finer level from the one before it interpolated onto its nodes, Newton
    first (where the coarse form is near the fine one's equilibrium, a few Newton steps instead of a
    relaxation whose step count grows with the node count; on the physical pavilion it is not, and
    the level relaxes from there: docs/resolution.md). Every level's solve and metrics go into
    ``levels``; the last is ``net``'s. The coarser levels are what the error estimate needs anyway."""
    plain = design.model_copy(update={"crossing_contact": False})
    coarse = cable_net(pattern, design, None)
    ladder = resolution_ladder(float(net.resolution or 0.0), coarse)
    prev_net, prev = coarse, None
    for h in [None, *ladder]:
        if h is None:
            cur_net = coarse
        else:
            cur_net = net if h == ladder[-1] else cable_net(pattern, design, h)
        cur = model if h == ladder[-1] else shell_network(pattern, cur_net, plain)
        last = h == ladder[-1]
        # the verdict is the finest level's; relaxation's step budget grows with the nodes (max_seconds bounds it)
        level_opts = replace(opts, compute_stability=opts.compute_stability and last,
                             max_iterations=opts.max_iterations * max(1, cur_net.n_nodes // coarse.n_nodes))
        if prev is None:
            result = solve(cur.network, options=replace(level_opts, perturbation=cur.perturbation))
        else:
            result = _from_coarse(cur, cur_net, prev_net, prev, level_opts)
        levels.append(Level(cur_net, cur, result, _shape_metrics(plain, pattern, cur_net, cur, result)))
        prev_net, prev = cur_net, result
    return levels[-1].result


LEVEL_NEWTON_STEPS = 100
"""Newton steps the first refined level tries from level 0's form before it relaxes from there instead:
level 0 is far from the membrane's answer (the weightless pavilion's apex rises from 3.54 to 4.45 m), and
Newton from it did not converge in 400 steps either (measured: 5.6 s spent, then relaxation)."""
REFINED_NEWTON_STEPS = 400
"""...and a level from a refined coarser level, which is near its answer (the apex moves by 7 cm): Newton
needs more than 100 steps there, most of them spent while some thousand cables go slack or taut, and then
converges (measured, the weightless pavilion at 0.063 m, 4,620 nodes: 113 steps, 1.9 s, against 10.6 s
for 100 steps and then relaxation; docs/resolution.md)."""


def _from_coarse(cur: ShellModel, cur_net: CableNet, prev_net: CableNet, prev: SolveResult,
                 opts: SolverOptions) -> SolveResult:
    """A level's solve from the coarser level's form: interpolated onto its nodes (supports in place,
    a pocket's tied nodes at their rest distance from the strut end), Newton first; where that does not
    converge, relaxation and Newton from the same start (not the flat one: it is nearer)."""
    x = np.array(cur.network.nodes)
    x[:cur_net.n_nodes] = interpolate(prev_net, prev.nodes[:prev_net.n_nodes], cur_net)
    fixed = cur.network.fixed
    x[fixed] = cur.network.nodes[fixed]
    if cur.n_ties:  # a pocket's nodes at their rest distance from the strut end, along the coarse form
        s = cur.n_struts
        ties = cur.network.edges[s:s + cur.n_ties]
        d = x[ties[:, 1]] - x[ties[:, 0]]
        length = np.linalg.norm(d, axis=1)
        rest = cur.network.rest_length[s:s + cur.n_ties]
        x[ties[:, 1]] = x[ties[:, 0]] + d * (rest / np.where(length > 0, length, 1.0))[:, None]
    start = cur.network.at(x)
    t0 = time.perf_counter()
    steps = LEVEL_NEWTON_STEPS if prev_net.resolution is None else REFINED_NEWTON_STEPS
    polish = newton_polish(start, x, tol_rel=opts.tolerance, max_iter=steps,
                           deadline=t0 + opts.max_seconds)
    spent = (time.perf_counter() - t0) * 1e3
    begin = start.at(polish.x) if polish.converged else start
    result = solve(begin, options=replace(opts, perturbation=None, newton_start=1.0 if polish.converged
                                          else opts.newton_start, max_seconds=max(opts.max_seconds - spent / 1e3, 1.0)))
    if not result.converged and polish.residual_rel < result.residual_rel:
        # the relaxation from the start ended farther from equilibrium than Newton had got (measured at
        # 17,826 nodes: Newton stalled at 4.7e-9 with some 670 cables at zero strain, the relaxation ended
        # at 0.88 after 120 s): the level keeps Newton's state, and says so
        result = stopped_at(start, polish.x, opts, f"Newton from the coarser level's form stalled after "
                            f"{polish.iterations} steps ({polish.reason.value}) at relative residual "
                            f"{polish.residual_rel:.2e}, and relaxation from that start ended at "
                            f"{result.residual_rel:.2e}", result.iterations, result.newton_iterations)
        spent = (time.perf_counter() - t0) * 1e3 - result.solve_ms  # the polish and the relaxation after it
    return replace(result, solve_ms=result.solve_ms + spent, newton_iterations=result.newton_iterations
                   + polish.iterations)


def _form(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, opts: SolverOptions,
          levels: list[Level] | None = None) -> SolveResult:
    """Form-find. A resolution level through the coarser levels (:func:`_levels_form`). With crossing
    contact in two steps, as the shell is built: the struts first as straight axial members from the
    flat start (a strut hinged at its crossing would fold at half its length, where the flat start
    holds it), then from that form with the crossings bending and bearing."""
    levels = [] if levels is None else levels
    if design.crossing_contact and design.feet == "table":
        return _on_table(design, pattern, net, model, opts)
    if not design.crossing_contact:
        if net.resolution is None:
            return solve(model.network, options=opts)
        return _levels_form(design, pattern, net, model, opts, levels)
    plain = shell_network(pattern, net, design.model_copy(update={"crossing_contact": False}))
    first = solve(plain.network, options=replace(opts, perturbation=plain.perturbation)) \
        if net.resolution is None else _levels_form(design, pattern, net, plain, opts, levels)
    if not first.converged:
        members = model.network.n_members  # the failure, on the crossing model's nodes and members
        return replace(first, nodes=model.crossing_start(first.nodes), forces=np.zeros(members),
                       lengths=np.zeros(members))
    start = model.network.at(model.crossing_start(first.nodes))
    t0 = first.solve_ms
    # from near an equilibrium Newton goes first: relaxation crawls along the struts' bending
    second = solve(start, options=replace(opts, perturbation=None, newton_start=1.0,
                                          max_newton_iterations=max(opts.max_newton_iterations, 40)))
    return replace(second, solve_ms=second.solve_ms + t0, iterations=second.iterations + first.iterations,
                   newton_iterations=second.newton_iterations + first.newton_iterations)


TABLE_RELAX_STEPS = 2_000_000
"""Relaxation steps at most for a piece laid on the table: its slack knit settles onto the floor
(about 250,000 steps for the 1:20 study at 5 mm)."""
TABLE_NEWTON_STEPS = 60
TABLE_NEWTON_START = 1e-6
"""Relative residual the relaxation reaches before Newton on the table. From looser starts Newton
(penalty contacts, where the relaxation holds reactions) ran out of damped steps, and relaxation
resumed from where its steps had got to, again and again: the course-first study from a 10 mm
start used 2,000,000 steps and 131 s without converging; relaxed to 1e-6 first, Newton finishes."""


def _on_table(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel,
              opts: SolverOptions) -> SolveResult:
    """``feet: table`` with crossing contact: the piece form-found free and weightless first, then laid
    on ``design.table_face`` and solved under its own weight with the floor under it.

    Why in that order, measured on the 1:20 study at 5 mm: from the flat start on the floor the
    crossings must lift the whole piece off it at once, and neither Newton nor relaxation got there
    (relative residual 0.64 after 200,000 steps). The free piece's curl is a zero-energy motion (its
    lifted and lowered forms have the same energy to six digits); on the table its weight takes that
    motion out, and each order settles to one form from either start (``benchmarks.contact``). A
    resolution level's coarser levels are the free piece's, so this form has no error estimate."""
    free_design = design.model_copy(update={"feet": "none", "self_weight": False})
    free = _form(free_design, pattern, net, shell_network(pattern, net, free_design), opts)
    if not free.converged:
        return replace(free, message=f"the free piece, before it is laid on the table: {free.message}")
    start = laid_on_table(model, free.nodes, design.table_face)
    found = solve(model.network.at(start), options=replace(
        opts, perturbation=None, max_iterations=max(opts.max_iterations, TABLE_RELAX_STEPS),
        newton_start=min(opts.newton_start, TABLE_NEWTON_START),
        max_newton_iterations=max(opts.max_newton_iterations, TABLE_NEWTON_STEPS)))
    return replace(found, solve_ms=found.solve_ms + free.solve_ms, iterations=found.iterations + free.iterations,
                   newton_iterations=found.newton_iterations + free.newton_iterations)


def laid_on_table(model: ShellModel, x: FloatArray, face: str) -> FloatArray:
    """The free form ``x`` turned (half a turn about the x axis, if need be) so that ``face`` is down,
    and lowered onto z = 0. The membrane lies on the first strut's side of each crossing (the contact's
    ``sign n``): 'membrane' puts that side's mean down, 'struts' up."""
    net = model.network
    _, grad = contact_gradient(x, net.contacts, net.contact_gap, net.contact_sign)
    up = float(np.mean(grad[:, 1, 2]))  # z of sign n, d gap / d x_a: towards the membrane
    out = np.array(x, dtype=float)
    if (up > 0.0) == (face == "membrane"):
        out[:, 1:] *= -1.0  # a half turn about x: the wale axis stays the wale axis
    out[:, 2] -= out[:, 2].min()
    return out


def _structure_stage(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, result: SolveResult,
                     metrics: dict[str, Any], reasons: list[str]) -> Structure | None:
    """Run the structure stage on a found form, adding its metrics and reasons."""
    if not result.converged:
        metrics["structurally_sound"] = False
        reasons.append("structure: not checked, the form was not found")
        return None
    found = structure(design, pattern, net, model, result)
    metrics.update(found.metrics)
    reasons += found.reasons
    return found
