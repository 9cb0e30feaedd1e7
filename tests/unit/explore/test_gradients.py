"""Gradients of a form's metrics (issue 36, item 2) against central differences of whole evaluations: each side a
design of its own, form-found from the flat start to 1e-10 and scored. Nothing is shared with the gradient's
route (a solve with the tangent at the form, the builder and the metrics' formulas differenced at that form)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from core.explore.gradients import GRADIENT_SOLVER, NotDifferentiable, gradients
from core.explore.objective import apply_point, bounds_of
from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.presets import preset

WHOLE_STEP = 1e-4
"""The whole evaluations' step, relative: their truncation error is of its square (1e-8), their noise of the
solve's tolerance over it."""
AGREE = 1e-5
"""Relative agreement asked of every derivative (the issue's)..."""
FLOOR = 1e-6
"""A derivative below this fraction of the metric over the parameter counts as zero..."""
ESTIMATE = 10.0
"""The gradient's own accuracy is an estimate of its order (round-off over the step times the tangent's condition):
an ill-conditioned form's is held to that order (measured on the weightless pavilion: up to 3.2 times it, on the
lowest opening's height against the row spacing)."""
ZERO = 1e-7
"""...and any derivative agrees within this fraction of the metric over the parameter: the whole evaluations' own
noise (a form to 1e-10 over a step of 1e-4 bounds it near 1e-6; measured up to 2e-8 on the apex's curvatures, a
second derivative of the form)."""


def _central(params: dict[str, Any], name: str, value: float) -> tuple[dict[str, Any], dict[str, Any], float]:
    lo, hi, _ = bounds_of(name)
    h = WHOLE_STEP * (abs(value) or 1.0)
    up, down = min(value + h, hi), max(value - h, lo)
    plus = evaluate(Design(**apply_point(params, {name: up})), compute="form", solver=GRADIENT_SOLVER)
    minus = evaluate(Design(**apply_point(params, {name: down})), compute="form", solver=GRADIENT_SOLVER)
    assert plus.result is not None and minus.result is not None
    assert plus.result.converged and minus.result.converged
    return plus.metrics, minus.metrics, up - down


def _check(params: dict[str, Any], names: list[str], ill_conditioned: bool = False) -> int:
    """Every metric's derivative against the whole evaluations' (to :data:`AGREE`, or for an ill-conditioned form to
    the accuracy the gradient reports, which must then say it is worse); how many were compared nonzero."""
    g = gradients(params, names)
    assert g.differentiable, g.kinks
    assert g.solves == len(names)
    assert (g.accuracy > AGREE) == ill_conditioned, g.accuracy
    agree = max(AGREE, ESTIMATE * g.accuracy)
    compared = 0
    for name in names:
        plus, minus, width = _central(params, name, g.parameters[name])
        for metric, row in g.gradient.items():
            fd = (plus[metric] - minus[metric]) / width
            floor = FLOOR * abs(g.metrics[metric]) / (abs(g.parameters[name]) or 1.0)  # of the log-derivative
            assert math.isfinite(row[name]), (metric, name)
            bound = max(agree * abs(fd), agree / AGREE * ZERO / FLOOR * floor, 1e-12)
            assert abs(row[name] - fd) <= bound, (metric, name, row[name], fd)
            compared += abs(fd) > floor
    return compared


def test_the_linear_pavilions_metrics_move_as_whole_evaluations_do() -> None:
    params = preset("pavilion-2019-linear").model_dump()
    compared = _check(params, ["course_stretch", "row_spacing", "wale_strut_lengths[0]"])
    assert compared >= 30  # apex, openings, curvatures, forces, areas: most metrics move with each


@pytest.mark.parametrize("seed", [1, 2])
def test_random_linear_designs_metrics_move_as_whole_evaluations_do(seed: int) -> None:
    rng = np.random.default_rng(seed)
    base = preset("pavilion-2019-linear").model_dump()
    point = {"course_stretch": rng.uniform(1.7, 2.2), "wale_stretch": rng.uniform(1.8, 2.3),
             "row_spacing": base["row_spacing"] * rng.uniform(0.9, 1.0),
             "cross_angle": base["cross_angle"] * rng.uniform(0.9, 1.1)}
    params = apply_point(base, point)
    assert _check(params, ["wale_stretch", "cross_angle"]) >= 15


@pytest.mark.slow
def test_the_weightless_physical_pavilions_metrics_move_as_whole_evaluations_do() -> None:
    """The physical model (the knit as triangles of tension-only fibres, real tubes), weightless, pinned feet:
    the knit's plies (two ends: a central difference) and the tube's diameter reach the form through the builder's
    stiffnesses, the stretch through the struts' rest lengths. Its tangent's condition is 3e8 (the slack knit floats
    beside the tubes): the gradient says it is good to about 1e-3, and it is held to that order. (The row spacing,
    the wale stretch and the cross angle are left out: their whole evaluations straddle a jump of the model, the hub
    triangles' sewn shapes, docs/guide/gradients.md.)"""
    base = preset("pavilion-2019").model_dump()
    params = {**base, "self_weight": False, "footing": {"kind": "pin"}, "knit": {**base["knit"], "plies": 2.0}}
    assert _check(params, ["course_stretch", "knit.plies", "strut_section.outer_diameter"], ill_conditioned=True) >= 30


@pytest.mark.slow
def test_a_knit_zones_plies_move_the_metrics_as_whole_evaluations_do() -> None:
    """The knit graded by region: the weightless physical pavilion with its outer half in the body yarn doubled; the
    zone's plies reach the form through its triangles' fibre laws alone (its band's bounds have no derivative: they
    move whole triangles between knits)."""
    base = preset("pavilion-2019").model_dump()
    zone = {"start": 0.5, "end": 1.0, "knit": {**base["knit"], "plies": 2.0}}
    params = {**base, "self_weight": False, "footing": {"kind": "pin"}, "knit_zones": [zone]}
    assert _check(params, ["knit_zones[0].knit.plies"], ill_conditioned=True) >= 10
    with pytest.raises(NotDifferentiable, match="piecewise constant"):
        gradients(params, ["knit_zones[0].start"])


def test_a_parameter_that_moves_nothing_has_a_zero_gradient() -> None:
    """upward_bias is the start's lift: the equilibrium it leads to, and so every metric, does not move with it."""
    g = gradients(preset("pavilion-2019-linear").model_dump(), ["upward_bias"])
    assert all(abs(row["upward_bias"]) <= 1e-6 * max(abs(g.metrics[m]), 1.0) for m, row in g.gradient.items())


def test_what_has_no_gradient_says_why() -> None:
    linear = preset("pavilion-2019-linear").model_dump()
    with pytest.raises(NotDifferentiable, match="integer parameter"):
        gradients(linear, ["n_petals"])
    with pytest.raises(KeyError):
        gradients(linear, ["no_such_field"])
    with pytest.raises(NotDifferentiable, match="socketed feet along gravity"):
        gradients(preset("pavilion-2019").model_dump(), ["course_stretch"])
    with pytest.raises(NotDifferentiable, match="table"):
        gradients(preset("study-1-20-table-course-first").model_dump(), ["course_stretch"])


def test_formfind_gradients_on_the_command_line() -> None:
    from service.cli import app

    runner = CliRunner()
    done = runner.invoke(app, ["formfind", "--preset", "pavilion-2019-linear", "--gradients", "course_stretch",
                               "--json"])
    assert done.exit_code == 0, done.output
    payload = json.loads(done.stdout)
    assert payload["differentiable"] and payload["solves"] == 1
    assert payload["gradient"]["apex_height"]["course_stretch"] > 0.0  # longer struts push the shell up
    bad = runner.invoke(app, ["formfind", "--preset", "pavilion-2019-linear", "--gradients", "n_petals"])
    assert bad.exit_code != 0 and "n_petals is an integer parameter" in bad.output


def test_gradation_fields_gradients_move_as_whole_evaluations_do() -> None:
    """The strut lengths' gradation (issue 36, item 1) at zero, today's design: its Legendre coefficients are
    design parameters like any other."""
    params = {**preset("pavilion-2019-linear").model_dump(), "length_grade_rows": (0.0, 0.0),
              "length_grade_columns": (0.0,)}
    assert _check(params, ["length_grade_rows[0]", "length_grade_rows[1]", "length_grade_columns[0]"]) >= 30
