"""Discretization errors of a resolution level's metrics, from the coarser levels it was found through
(Richardson extrapolation from the three finest, :func:`core.shell.metrics.richardson`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from core.shell.forms import Level
from core.shell.metrics import richardson
from core.shell.scorecard import ERROR_METRICS

__all__ = ["level_errors"]


def level_errors(levels: list[Level], metrics: Mapping[str, Any]) -> dict[str, Any]:
    """Each ERROR_METRICS metric's discretization error at the finest level (``<name>_error``), the
    observed orders and a summary of every level."""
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
