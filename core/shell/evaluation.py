"""The pipeline front: a design in, a scored shell out, computing only what is asked for.

``compute`` names the last stage needed:

- ``pattern``: the flat strut layout only (no cable net, no solve);
- ``fabrication``: the layout and the knitting checks (no cable net, no solve);
- ``form`` (the default): the cable net, form-finding, the form metrics and the geometric verdict
  (sweeps that only need the shape stop here);
- ``structure``: also the load cases, the structural checks and the structural
  verdict (:mod:`core.shell.structure`).

``metrics["verdict"]`` says what the evaluation promises (:func:`verdict`): ``feasible`` (it would stand and
can be made) only from the physical model's structure stage with every check passing; ``form only`` when the
shape and the knitting pass but no structural verdict was made (the linear sketch model, whose stiffnesses
are abstract, at any stage; a form-stage evaluation); ``layout only`` for the pattern and fabrication stages;
``infeasible`` when a check fails. ``metrics["feasible"]`` is the verdict ``feasible``.

``metrics["stage"]`` records the last stage computed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import numpy as np

from core.engine import SolveResult, SolverOptions, Status
from core.shell.cable_net import CableNet, cable_net
from core.shell.design import Design
from core.shell.estimates import level_errors
from core.shell.fabrication import Fabrication, fabrication
from core.shell.forms import Level, TimedOut, form_find
from core.shell.metrics import shape_metrics
from core.shell.model import ShellModel, build_model
from core.shell.pattern import StrutPattern, strut_pattern
from core.shell.scorecard import Metrics, form_metric_names
from core.shell.structure import Structure, structure

__all__ = ["Compute", "Evaluation", "Level", "evaluate", "verdict", "DEFAULT_SOLVER"]

DEFAULT_SOLVER = SolverOptions(tolerance=1e-9)
"""Budgets in steps (the same result on every host); the wall clock only as the solver's safety cap."""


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
    metrics: Metrics = field(default_factory=lambda: Metrics())
    reasons: list[str] = field(default_factory=list)
    structure: Structure | None = None
    levels: list[Level] = field(default_factory=list)
    """A resolution level's form: every level it was found through, coarsest first (level 0 first), the
    last the evaluation's own."""

    @property
    def feasible(self) -> bool | None:
        return self.metrics.get("feasible")

    @property
    def verdict(self) -> str | None:
        return self.metrics.get("verdict")

    def verdict_text(self) -> str:
        """The verdict with what it rests on, in a line."""
        v = self.verdict
        if v == "infeasible":
            return "infeasible: " + "; ".join(self.reasons)
        if v == "feasible":
            return "feasible: it stands under every load case and can be made"
        if v == "layout only":
            return "layout only: the layout and the knitting checks pass (no form was found)"
        why = ("the linear sketch model's stiffnesses are abstract" if self.design.membrane_model == "linear"
               else "the structure stage was not computed")
        return f"form only: the shape and the knitting pass, no structural verdict ({why})"

    def form_json(self) -> dict[str, Any]:
        """Nodes, struts, cables and forces of the form-found shell."""
        if self.result is None or self.model is None:
            return {}
        x = self.result.nodes[:self.model.n_body]  # without the sockets' anchors
        s = self.model.n_struts
        members = [
            {"i": int(i), "j": int(j), "force": float(f), "rest_length": float(r)}
            for (i, j), f, r in zip(*self.model.drawn_members(self.result.forces), strict=True)
        ]
        return {"nodes": x.tolist(), "struts": members[:s], "cables": members[s:],
                "feet": self.pattern.feet.tolist(), "status": self.result.status.value}


def evaluate(design: Design, *, compute: Compute | str = Compute.FORM,
             solver: SolverOptions = DEFAULT_SOLVER) -> Evaluation:
    """Score ``design`` up to the stage ``compute`` (see the module); never raises for a valid design."""
    compute = Compute(compute)
    pattern = strut_pattern(design)
    metrics = Metrics(n_struts=pattern.n_struts, n_feet=int(pattern.feet.size), stage=compute.value)
    if compute is Compute.PATTERN:
        metrics.update(_verdict(design, compute, metrics, []))
        return Evaluation(design, compute, pattern, metrics=metrics)
    fab = fabrication(pattern, design)
    metrics.update(fab.metrics())  # type: ignore[typeddict-item]
    if compute is Compute.FABRICATION:
        metrics.update(_verdict(design, compute, metrics, fab.reasons))
        return Evaluation(design, compute, pattern, fabrication=fab, metrics=metrics,
                          reasons=list(fab.reasons))
    net = cable_net(pattern, design)
    model = build_model(pattern, net, design)
    opts = replace(solver, perturbation=model.perturbation)
    levels: list[Level] = []
    try:
        result, model = form_find(design, pattern, net, model, opts, levels)
    except TimedOut as stop:
        return _timed_out(design, compute, pattern, fab, net, model, metrics, stop)
    metrics.update(shape_metrics(design, pattern, net, model, result))  # type: ignore[typeddict-item]
    if net.resolution is not None:
        metrics.update(level_errors(levels, metrics))  # type: ignore[typeddict-item]
    metrics.update(_solve_metrics(result))
    reasons = _form_reasons(design, result, metrics) + fab.reasons
    found = None
    if compute is Compute.STRUCTURE:
        try:
            found = _structure_stage(design, pattern, net, model, result, metrics, reasons)
        except TimedOut as stop:
            return _timed_out(design, compute, pattern, fab, net, model, metrics, stop)
    metrics.update(_verdict(design, compute, metrics, reasons))
    return Evaluation(design, compute, pattern, fabrication=fab, cable_net=net, model=model,
                      result=result, metrics=_finite(metrics), reasons=reasons, structure=found, levels=levels)


def verdict(design: Design, compute: Compute | str, structurally_sound: bool | None, reasons: list[str]) -> str:
    """What an evaluation of ``design`` up to ``compute`` promises (see the module): ``feasible`` only when the
    physical model's structure stage found the shell sound and no check failed."""
    compute = Compute(compute)
    if reasons:
        return "infeasible"
    if compute in (Compute.PATTERN, Compute.FABRICATION):
        return "layout only"
    if compute is Compute.STRUCTURE and design.membrane_model == "physical" and structurally_sound is True:
        return "feasible"
    return "form only"


def _verdict(design: Design, compute: Compute, metrics: Metrics, reasons: list[str]) -> Metrics:
    v = verdict(design, compute, metrics.get("structurally_sound"), reasons)
    return Metrics(verdict=v, feasible=v == "feasible")


def _solve_metrics(result: SolveResult) -> Metrics:
    return Metrics(converged=result.converged, status=result.status.value, residual_rel=result.residual_rel,
                   solve_ms=result.solve_ms, stable=result.stable,
                   min_stiffness_eigenvalue=result.min_stiffness_eigenvalue)


def _finite(metrics: Metrics) -> Metrics:
    """Non-finite floats as None (a JSON null): no metric is ever NaN."""
    for key, value in metrics.items():
        if isinstance(value, float) and not np.isfinite(value):
            metrics[key] = None  # type: ignore[literal-required]
    return metrics


def _timed_out(design: Design, compute: Compute, pattern: StrutPattern, fab: Fabrication, net: CableNet,
               model: ShellModel, metrics: Metrics, stop: TimedOut) -> Evaluation:
    """A solve reached the safety cap: status ``timeout``, no form or structure metric (the state it
    stopped in depends on the host's speed), not feasible."""
    for name in form_metric_names():
        metrics.pop(name, None)  # type: ignore[misc]
    metrics.update(Metrics(converged=False, status=Status.TIMEOUT.value, solve_ms=stop.result.solve_ms))
    reasons = [f"timeout: {stop}", *fab.reasons]
    metrics.update(_verdict(design, compute, metrics, reasons))
    return Evaluation(design, compute, pattern, fabrication=fab, cable_net=net, model=model, result=stop.result,
                      metrics=metrics, reasons=reasons)


def _form_reasons(design: Design, result: SolveResult, metrics: Metrics) -> list[str]:
    """Why the form is not feasible: not found, too low, below ground, openings too low, unstable."""
    reasons = []
    if result.status is not Status.CONVERGED:
        reasons.append(f"form-finding: {result.message}")
    if metrics["apex_height"] < design.min_apex_height:
        reasons.append(f"did not rise: apex_height {metrics['apex_height']:.3f} m < min_apex_height "
                       f"{design.min_apex_height:.3f} m")
    if not metrics["above_ground"]:
        floor = metrics.get("on_floor", 0)
        reasons.append(f"on the floor: {floor} free nodes rest on the ground" if floor and design.feet == "outer_row"
                       else "below ground: a free node is under z = 0")
    if metrics.get("standing_load", 1.0) < 1.0:
        snaps = result.extra.get("snaps") or [[metrics.get("standing_load", 0.0), None]]
        failed = snaps[-1][1]
        reasons.append(f"collapsed: along the gravity path from the weightless form the shell stood up to "
                       f"{metrics.get('standing_load', 0.0):.3g} x its weight"
                       + (f" and failed at {failed:.3g} x" if failed is not None else "")
                       + "; the form reported is where the whole weight took it from there")
    if metrics["min_opening_height"] < design.required_opening_height:
        reasons.append(f"openings too low: min_opening_height {metrics['min_opening_height']:.2f} m < "
                       f"required_opening_height {design.required_opening_height:.2f} m")
    if result.converged and result.stable is None:
        reasons.append("stability not checked: the solver options turned it off")
    elif result.converged and not result.stable:
        lam = result.min_stiffness_eigenvalue
        if lam is not None and lam >= 0.0:
            reasons.append(f"unstable: a mechanism, the tangent is singular (smallest eigenvalue {lam:.3g} N/m, "
                           f"zero to round-off against its stiffest entries)")
        else:
            reasons.append(f"unstable: smallest tangent stiffness eigenvalue {lam:.3g} N/m is negative")
    return reasons


def _structure_stage(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, result: SolveResult,
                     metrics: Metrics, reasons: list[str]) -> Structure | None:
    """Run the structure stage on a found form, adding its metrics and reasons."""
    if not result.converged:
        metrics["structurally_sound"] = False
        reasons.append("structure: not checked, the form was not found")
        return None
    if metrics.get("standing_load", 1.0) < 1.0 or (design.feet == "outer_row" and metrics.get("on_floor")):
        # load cases from a collapsed form would report demands of a state no builder designs for
        metrics.update(Metrics(structurally_sound=False, load_factor=0.0))
        reasons.append("structure: not checked, the form does not stand under its own weight (load_factor 0)")
        return None
    found = structure(design, pattern, net, model, result)
    metrics.update(found.metrics)  # type: ignore[typeddict-item]
    if design.membrane_model == "physical":  # the sketch model's abstract springs make no verdict
        reasons += found.reasons
    return found
