"""Budgets that do not depend on the host: a solve out of steps hands back the state nearest equilibrium
it had, and the wall-clock safety cap ends an evaluation as ``timeout`` with no form metric (where a
capped solve stopped depends on the host's speed, so it is no result)."""

from __future__ import annotations

import pytest

from core.engine.solver import SolverOptions, Status, solve
from core.engine.tangent import residual_norms
from core.shell import evaluate, preset
from core.shell.scorecard import form_metric_names


@pytest.mark.slow
def test_a_solve_out_of_steps_never_returns_a_state_farther_than_its_start() -> None:
    """The physical pavilion's form under 5 % more load, to a tolerance it cannot reach in 3,000 steps:
    the relaxation wanders off, and the solve says so and returns the nearest to equilibrium it had (the
    start, or a Newton polish's state nearer than it), never where the relaxation ended farther."""
    design = preset("pavilion-2019")
    ev = evaluate(design.model_copy(update={"footing": design.footing.model_copy(update={"kind": "pin"})}),
                  compute="form")
    assert ev.result is not None and ev.result.converged
    net = ev.model.network
    x = ev.result.nodes
    heavier = net.at(x).with_loads(net.loads * 1.05)
    start_rel = residual_norms(heavier, x)[1]
    res = solve(heavier, options=SolverOptions(tolerance=1e-13, max_iterations=3000))
    assert res.status is Status.MAX_ITERATIONS
    assert res.residual_rel <= start_rel
    assert "the nearest to equilibrium it had" in res.message
    assert residual_norms(heavier, res.nodes)[1] == pytest.approx(res.residual_rel, rel=1e-9)


def test_the_safety_cap_ends_an_evaluation_as_timeout_with_no_form_metric() -> None:
    ev = evaluate(preset("pavilion-2019-linear"), solver=SolverOptions(max_seconds=1e-9))
    assert ev.metrics["status"] == "timeout" and ev.metrics["converged"] is False
    assert ev.metrics["feasible"] is False and ev.reasons[0].startswith("timeout: form-finding: timeout: ")
    assert "safety cap of 1e-09 s" in ev.reasons[0]
    assert not set(form_metric_names()) & set(ev.metrics), set(form_metric_names()) & set(ev.metrics)
    assert ev.metrics["fabricable"] is True and ev.metrics["n_struts"] == 90  # what does not depend on it stays
    assert ev.result is not None and ev.result.status is Status.TIMEOUT
    assert ev.result.stable is None and ev.result.min_stiffness_eigenvalue is None
