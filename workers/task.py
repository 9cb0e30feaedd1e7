"""The one task: evaluate a design with ``core`` and shape the result row. No database here."""

from __future__ import annotations

import math
from typing import Any

from core.engine.formpack import pack_form
from core.engine.solver import Status
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.versions import SOLVER_VERSION
from service.store.models import METRIC_COLUMNS

__all__ = ["run_design"]


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def _gradients(design: Design, ev: Any, names: list[str]) -> dict[str, Any]:
    """The gradients of the evaluation's metrics (``core.explore.structure_gradients.metric_gradients``) as stored,
    or why there are none."""
    from core.explore.structure_gradients import metric_gradients

    return _clean(metric_gradients(design, names, ev))


def run_design(params: dict[str, Any], gradients: list[str] | None = None) -> dict[str, Any]:
    """Evaluate (to the structure stage when the design asks for it); returns a ``results`` row, with the
    gradients of its metrics with respect to ``gradients`` under ``"gradients"`` when asked."""
    design = Design.model_validate(params)
    ev = evaluate(design, compute=Compute.wanted_by(design))
    metrics = {k: _clean(v) for k, v in ev.metrics.items()}
    metrics["reasons"] = ev.reasons
    row: dict[str, Any] = {k: metrics.get(k) for k in METRIC_COLUMNS}
    form = None
    if ev.result is not None and ev.model is not None and ev.result.status is not Status.TIMEOUT:
        # a form capped by the wall clock depends on the host's speed: no form is stored for it
        found = ev.structure
        edges, forces, rest = ev.model.drawn_members(ev.result.forces)
        body = ev.model.n_body  # the sockets' anchors are no part of the shell
        form = pack_form(nodes=ev.result.nodes[:body], edges=edges, forces=forces,
                         rest_length=rest, feet=ev.pattern.feet, n_struts=ev.model.n_struts,
                         status=ev.result.status.value,
                         strut_utilization=None if found is None else found.strut_utilization(),
                         cases=None if found is None else {c.name: c.nodes[:body] for c in found.cases})
    row.update(solver_version=SOLVER_VERSION, status=str(metrics.get("status", "")), metrics=metrics, form=form)
    if gradients:
        row["gradients"] = _gradients(design, ev, gradients)
    return row
