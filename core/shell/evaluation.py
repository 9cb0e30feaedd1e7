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

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from core.engine.solver import SolveResult, SolverOptions, Status, solve
from core.shell.cable_net import CableNet, cable_net
from core.shell.design import Design
from core.shell.fabrication import Fabrication, fabrication
from core.shell.metrics import form_metrics
from core.shell.pattern import StrutPattern, strut_pattern
from core.shell.shell import ShellModel, shell_network
from core.shell.structure import Structure, structure

__all__ = ["Compute", "Evaluation", "evaluate", "DEFAULT_SOLVER"]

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
    result = _form(design, pattern, net, model, opts)
    metrics.update(form_metrics(pattern, net, result, model.n_struts, design.hub_radius, design.head_height,
                                model.strut_forces(result.forces), result.forces[model.cables]))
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
                      result=result, metrics=metrics, reasons=reasons, structure=found)


def _form(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, opts: SolverOptions) -> SolveResult:
    """Form-find. With crossing contact in two steps, as the shell is built: the struts first as straight
    axial members from the flat start (a strut hinged at its crossing would fold at half its length,
    where the flat start holds it), then from that form with the crossings bending and bearing."""
    if not design.crossing_contact:
        return solve(model.network, options=opts)
    plain = shell_network(pattern, net, design.model_copy(update={"crossing_contact": False}))
    first = solve(plain.network, options=replace(opts, perturbation=plain.perturbation))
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
