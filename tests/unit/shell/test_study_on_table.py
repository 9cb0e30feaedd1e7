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

pytestmark = pytest.mark.slow  # four form-findings of a 5 mm membrane: minutes


def _on_table(order: str, bias: float | None):
    """The preset on its table, from ``bias`` up (None: the preset's own start)."""
    design = preset(f"study-1-20-table-{order}")
    assert (design.feet, design.table_face, design.membrane_resolution) == ("table", "membrane", 0.005)
    own = {} if bias is None else {"upward_bias": bias}
    ev = evaluate(Design(**{**design.model_dump(), **own}), compute="form")
    assert ev.result is not None and ev.result.converged, ev.result.message if ev.result else "no result"
    return ev


@pytest.fixture(scope="module")
def runs():
    return {(order, bias): _on_table(order, bias)
            for order, bias in (("course-first", 0.005), ("course-first", -0.005), ("course-first", None),
                                ("wale-first", None))}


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
    cf, wf = runs[("course-first", 0.005)], runs[("wale-first", None)]
    n = len(cf.pattern.ends)
    cf_wale, cf_course = quadric_arcs(cf.result.nodes[:n])
    wf_wale, wf_course = quadric_arcs(wf.result.nodes[:n])
    assert cf_wale > 1.2 * wf_wale  # the wale axis: the course-wise strut is perpendicular to it
    assert wf_course > 1.5 * cf_course  # the course axis: the wale-wise strut
    # and seen from the side, as the paper measured its models (benchmarks.insertion_order: on this face and
    # mesh from every start; not on the other face, nor at 6.5 mm): wale-first's course axis 5.1-5.3 1/m against
    # course-first's 0.9-3.6, course-first's wale axis 0.9 against 0.3
    (scf_wale, scf_course), (swf_wale, swf_course) = _side(cf), _side(wf)
    assert abs(scf_wale) > 2 * abs(swf_wale) and abs(swf_course) > 1.3 * abs(scf_course)
    # the same direction from the lowered start and from the preset's own, each axis's side view of the same sign,
    # the wale axis within a quarter. The course axis is not compared: the forms agree to 0.2 mm in height on
    # pieces 4-7 mm high, and the course-wise chord of 91 mm turns that into 0.9 to 3.6 1/m between the starts
    for bias in (-0.005, None):
        lw, lc = _side(runs[("course-first", bias)])
        assert abs(lw) > 2 * abs(swf_wale) and abs(swf_course) > 1.3 * abs(lc)
        assert np.sign(lw) == np.sign(scf_wale) and np.sign(lc) == np.sign(scf_course)
        assert np.isclose(lw, scf_wale, rtol=0.25), (bias, lw, scf_wale)


def test_both_orders_converge_from_their_own_starts(runs) -> None:
    """The presets as they are (10 mm up): each converges on its table (course-first did not, from the struts'
    start kinked at their crossings, before 0.19.0), to the form the 5 mm starts find."""
    for order in ("course-first", "wale-first"):
        ev = runs[(order, None)]
        assert ev.result.converged and ev.result.residual_rel <= 1e-9
    own, up = runs[("course-first", None)].result.nodes, runs[("course-first", 0.005)].result.nodes
    assert np.allclose(own[:, 2], up[:, 2], atol=2e-4)


def test_the_knit_lies_on_the_table_under_the_first_strut(runs) -> None:
    ev = runs[("course-first", 0.005)]
    x, contacts = ev.result.nodes, ev.model.network.contacts
    first, second = x[contacts[:, 1], 2], x[contacts[:, 4], 2]
    assert np.all(contacts[:, 1] < ev.cable_net.n_nodes)  # the first strut's crossing is a node of the knit
    assert np.all(second > first)
    assert np.all(second - first > 0.9 * ev.model.network.contact_gap)
