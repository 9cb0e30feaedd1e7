"""Gradients of the structure stage's demands (issue 36, item 2) against central differences of whole evaluations,
each side a design of its own evaluated from the flat start to the structure stage: its form, its load cases, its
checks. Nothing is shared with the gradient's route (a solve with each standing case's tangent at its state, the
builder and the checks differenced there)."""

from __future__ import annotations

import pytest

from core.explore.gradients import GRADIENT_SOLVER, NotDifferentiable
from core.explore.objective import apply_point, point_of
from core.explore.structure_gradients import DEMANDS, structure_gradients
from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.materials import KnitMaterial, j_curve
from core.shell.presets import preset

AGREE = 1e-5
"""Relative agreement asked (the issue's)."""
SMALL = dict(membrane_model="physical", rows=2, columns=2, petal_length=2.0, row_spacing=0.6, column_spacing=0.4,
             knit=KnitMaterial(wale=j_curve(6000.0), course=j_curve(3000.0)).model_dump(),
             loads={"wind_pressure": 0.0})
"""A small physical shell whose load cases stand but the apex load's (tests/integration/test_api.py); without wind,
whose follower pressure the gradient holds at its settled values."""


@pytest.mark.slow
def test_the_demands_of_the_standing_cases_move_as_whole_evaluations_do() -> None:
    design = Design(**SMALL)
    names = ["strut_section.outer_diameter", "course_stretch"]
    ev = evaluate(design, compute="structure", solver=GRADIENT_SOLVER)
    g = structure_gradients(design, names, evaluation=ev)
    assert not g.kinks, g.kinks
    assert set(g.metrics) == set(DEMANDS) and all(g.metrics[m] == ev.metrics[m] for m in DEMANDS)
    params = design.model_dump()
    values = point_of(params, names)
    assert values is not None
    for p in names:
        h = 1e-4 * values[p]
        plus, minus = (evaluate(Design(**apply_point(params, {p: values[p] + s * h})), compute="structure",
                                solver=GRADIENT_SOLVER).metrics for s in (1, -1))
        for m in DEMANDS:
            fd = (plus[m] - minus[m]) / (2 * h)
            assert g.gradient[m][p] == pytest.approx(fd, rel=AGREE), (m, p, g.gradient[m][p], fd)


def test_no_structure_stage_no_gradient() -> None:
    design = preset("pavilion-2019-linear")
    with pytest.raises(NotDifferentiable, match="no structure stage"):
        structure_gradients(design, ["cable_ea"], evaluation=evaluate(design, compute="form"))


@pytest.mark.slow
def test_a_job_that_asks_for_gradients_gets_the_demands_too() -> None:
    """The worker's task, for a design that runs the structure stage: the form's metrics and the demands in one
    payload, each demand with the case that holds it (the numbers those of ``structure_gradients``)."""
    from workers.task import run_design

    names = ["course_stretch"]
    row = run_design(Design(**SMALL).model_dump(mode="json"), gradients=names)
    stored = row["gradients"]
    assert "error" not in stored and "structure_error" not in stored, stored
    mine = structure_gradients(Design(**SMALL), names)
    for m in DEMANDS:
        assert stored["gradient"][m]["course_stretch"] == pytest.approx(mine.gradient[m]["course_stretch"], rel=1e-9)
        assert stored["holder"][m] == mine.holder[m] == "visitor_push"
    assert "apex_height" in stored["gradient"]  # the form's metrics beside them


@pytest.mark.slow
def test_a_fit_under_a_demand_constraint_keeps_it() -> None:
    """Inverse design with a constraint on a structure-stage demand: the course stretch drawn towards the target's
    (a form of stretch 2.0) while the largest strut utilization stays at 9.4 or more (a stand-in for a bound that
    binds: it is 9.47 at the start's 1.9 and 9.05 at the target's). Each trial runs the structure stage; the answer
    keeps the constraint by whole evaluation and is nearer the target than the start."""
    from core.explore.fit import fit_to_target, form_surface

    base = Design(**SMALL).model_dump()
    target = evaluate(Design(**apply_point(base, {"course_stretch": 2.0})), compute="form", solver=GRADIENT_SOLVER)
    vertices, triangles = form_surface(target)
    fit = fit_to_target(base, ["course_stretch"], vertices, triangles, max_evaluations=8,
                        constraints={"max_strut_utilization": [">=", 9.4]})
    assert fit.history[0]["rms"] > fit.rms
    assert 1.9 < fit.parameters["course_stretch"] < 2.0
    ends = evaluate(Design(**apply_point(base, fit.parameters)), compute="structure", solver=GRADIENT_SOLVER)
    assert ends.metrics["max_strut_utilization"] >= 9.4 - 1e-6
