"""The paper's insertion-order effect on its 1:20 study model (paper Sec. 4.1, Fig. 10).

The paper: "Along a given axis, the shell curvature is greater when the strut perpendicular to the axis
is inserted first", the curvature taken from chord and height along the wale-wise and course-wise axes
of the 8-unit models. Here: the study at a 5 mm membrane (the first strut's crossing a node of the knit,
the second strut its own node a tube diameter off), form-found free and weightless, then laid on the
table on its knit under its own weight (``feet: table``, ``table_face: membrane``), with its units at
the pavilion's spacing-to-span ratios (19 and 17 mm apart): the presets ``study-1-20-table-*``.

Free, the piece's curl is a zero-energy motion: a lifted and a lowered start end in different forms of
the same energy (docs/studies/structure.md). On the table its weight takes that motion out:
- one order settles to the same form from a lifted and from a lowered start;
- along each axis the arc is greater when the perpendicular strut goes in first;
- the knit lies under the second strut at each crossing, the first strut between them.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.shell.design import Design
from core.shell.evaluation import evaluate
from core.shell.presets import preset
from tests.support.arcs import quadric_arcs

pytestmark = pytest.mark.slow  # three form-findings of a 5 mm membrane: minutes


def _on_table(order: str, bias: float):
    design = preset(f"study-1-20-table-{order}")
    assert (design.feet, design.table_face, design.membrane_resolution) == ("table", "membrane", 0.005)
    ev = evaluate(Design(**{**design.model_dump(), "upward_bias": bias}), compute="form")
    assert ev.result is not None and ev.result.converged, ev.result.message if ev.result else "no result"
    return ev


@pytest.fixture(scope="module")
def runs():
    return {(order, bias): _on_table(order, bias)
            for order, bias in (("course-first", 0.005), ("course-first", -0.005), ("wale-first", 0.005))}


def test_one_form_from_a_lifted_and_a_lowered_start(runs) -> None:
    up, down = runs[("course-first", 0.005)], runs[("course-first", -0.005)]
    n = len(up.pattern.ends)
    assert np.allclose(quadric_arcs(up.result.nodes[:n]), quadric_arcs(down.result.nodes[:n]), atol=0.02)
    # the same form up to a slide on the table (the floor holds no horizontal motion)
    a, b = up.result.nodes, down.result.nodes
    assert np.allclose(a[:, 2], b[:, 2], atol=2e-4)


def _side(ev) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """The paper's measure: the piece seen from the side along each axis, its chord-and-height curvature
    (signed: the sign says arch or trough), from the knit's nodes (core.shell.metrics.side_view)."""
    from core.shell.metrics import side_view

    knit = ev.result.nodes[:ev.cable_net.n_nodes]
    return side_view(knit, np.array([1.0, 0.0])).curvature, side_view(knit, np.array([0.0, 1.0])).curvature


def test_each_axis_curves_more_with_the_perpendicular_strut_first(runs) -> None:
    cf, wf = runs[("course-first", 0.005)], runs[("wale-first", 0.005)]
    n = len(cf.pattern.ends)
    cf_wale, cf_course = quadric_arcs(cf.result.nodes[:n])
    wf_wale, wf_course = quadric_arcs(wf.result.nodes[:n])
    assert cf_wale > 1.2 * wf_wale  # the wale axis: the course-wise strut is perpendicular to it
    assert wf_course > 1.5 * cf_course  # the course axis: the wale-wise strut
    # and seen from the side, as the paper measured its models (benchmarks.insertion_order: on this face and
    # mesh from either start; not on the other face, nor at 6.5 mm)
    (scf_wale, scf_course), (swf_wale, swf_course) = _side(cf), _side(wf)
    assert abs(scf_wale) > 2 * abs(swf_wale) and abs(swf_course) > 2 * abs(scf_course)
    # the same direction from the lowered start, each axis's side view of the same sign and within a quarter
    # (the two forms agree to 0.2 mm in height on pieces 4-7 mm high, and chord and height amplify that: with
    # one set of numpy, scipy and MKL builds the course axis read 2.13 and 2.44 1/m from the two starts)
    lw, lc = _side(runs[("course-first", -0.005)])
    assert abs(lw) > 2 * abs(swf_wale) and abs(swf_course) > 2 * abs(lc)
    assert np.sign(lw) == np.sign(scf_wale) and np.sign(lc) == np.sign(scf_course)
    assert np.allclose((lw, lc), (scf_wale, scf_course), rtol=0.25), ((lw, lc), (scf_wale, scf_course))


def test_the_knit_lies_on_the_table_under_the_first_strut(runs) -> None:
    ev = runs[("course-first", 0.005)]
    x, contacts = ev.result.nodes, ev.model.network.contacts
    first, second = x[contacts[:, 1], 2], x[contacts[:, 4], 2]
    assert np.all(contacts[:, 1] < ev.cable_net.n_nodes)  # the first strut's crossing is a node of the knit
    assert np.all(second > first)
    assert np.all(second - first > 0.9 * ev.model.network.contact_gap)
