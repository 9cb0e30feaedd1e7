"""The shell model's crossings: split struts, hinges, contacts, and the
insertion order as one source of truth for the model and the assembly documents."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from core.engine.elements.contacts import contact_gaps
from core.knit.assembly import insertion_order
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.materials import Footing
from core.shell.model import build_model
from core.shell.pattern import COURSE, crossings, strut_pattern
from core.shell.presets import preset
from tests.support.references import strut_distance


def _model(**update: object):
    """The pavilion on the bar net (crossing contact is wired to it), with and without crossings, on pins
    (sockets are not wired to crossing contact)."""
    design = preset("pavilion-2019").model_copy(update={"membrane_element": "bars", "footing": Footing(), **update})
    pattern = strut_pattern(design)
    return design, pattern, build_model(pattern, cable_net(pattern, design), design)


def test_every_unit_crosses_once_at_its_struts_middles() -> None:
    pattern = strut_pattern(preset("pavilion-2019"))
    pairs, where = crossings(pattern)
    assert len(pairs) == pattern.n_struts // 2  # 45: one crossing per unit, none between units
    assert np.all(pattern.row[pairs[:, 0]] == pattern.row[pairs[:, 1]])
    assert np.all(pattern.kind[pairs[:, 0]] != pattern.kind[pairs[:, 1]])
    np.testing.assert_allclose(where, 0.5, atol=1e-12)  # a unit's struts share their midpoint


def test_contact_off_leaves_the_network_as_it_was() -> None:
    _, _, off = _model()
    assert off.network.n_nodes == 180 and len(off.network.contacts) == 0 and len(off.network.hinges) == 0


@pytest.mark.parametrize("order", ["course_first", "wale_first"])
def test_the_order_sets_which_strut_lies_on_the_membrane_side(order: str) -> None:
    design, pattern, model = _model(crossing_contact=True, insertion_order=order)
    net = model.network
    assert net.n_nodes == 180 + 90 and len(net.hinges) == 90 and len(net.contacts) == 45
    first = model.contact_struts[:, 0]
    wanted = COURSE if order == "course_first" else 1 - COURSE
    assert np.all(pattern.kind[first] == wanted)
    # the assembly documents insert that strut first in every unit
    step = {s: k for k, s in enumerate(insertion_order(pattern, design.first_kind))}
    assert all(step[int(a)] < step[int(b)] for a, b in model.contact_struts)
    # segments: a strut's pieces add up to its length; masses and loads to the same weight
    s = pattern.n_struts
    total = net.rest_length[:s].copy()
    np.add.at(total, model.segment_strut, net.rest_length[model.cables.stop:])
    np.testing.assert_allclose(total, pattern.physical_length)
    _, _, off = _model()
    assert net.loads[:, 2].sum() == pytest.approx(off.network.loads[:, 2].sum(), rel=1e-12)


def test_the_start_puts_every_first_strut_on_its_side() -> None:
    _, _, model = _model(crossing_contact=True)
    _, _, off = _model()
    ends = off.network.nodes + off.perturbation
    x = model.crossing_start(ends)
    net = model.network
    assert contact_gaps(x, net.contacts, net.contact_gap, net.contact_sign).min() >= -1e-12


def test_per_unit_orders_are_checked_and_read_row_by_row() -> None:
    base = preset("pavilion-2019")
    with pytest.raises(ValidationError, match="insertion_order: needs one order per unit of a petal"):
        Design(**{**base.model_dump(), "insertion_order": ("course_first",) * 3})
    mixed = ("course_first",) * 14 + ("wale_first",)
    design = Design(**{**base.model_dump(), "insertion_order": mixed})
    assert design.first_kind(4, 2) == "wale" and design.first_kind(0, 0) == "course"


def test_the_knit_along_each_second_strut_runs_over_the_first() -> None:
    _, pattern, model = _model(crossing_contact=True)
    _, _, off = _model()
    net = model.network
    c = off.n_cables
    assert model.n_cables == c + 45  # one more knit strip piece per crossing
    strips = model.n_struts + c - pattern.n_struts  # strut 0's strip in the cable block
    for q, (_, second) in enumerate(model.contact_struts):
        over = net.contacts[q, 1]  # the first strut's crossing node
        a, b = net.edges[strips + second], net.edges[model.n_struts + c + q]
        assert tuple(a) == (2 * second, over) and tuple(b) == (over, 2 * second + 1)
        whole = off.network.rest_length[strips + second]
        assert net.rest_length[strips + second] + net.rest_length[model.n_struts + c + q] == pytest.approx(whole)


def test_a_loose_piece_has_no_supports_and_no_ground() -> None:
    design = preset("study-1-20-course-first")
    pattern = strut_pattern(design)
    assert design.feet == "none" and len(pattern.feet) == 0
    net = build_model(pattern, cable_net(pattern, design), design).network
    assert not net.fixed.any() and not net.ground


@pytest.mark.slow
def test_the_study_model_with_contact_keeps_its_struts_apart() -> None:
    """At the nodes the gap holds to F / k; the bent struts' true crossing, which slides away from
    the crossing nodes (material points: 3-6 mm here), comes up to 6 % closer (docs/studies/structure.md):
    bounded here at 10 %."""
    from core.engine.elements.contacts import contact_forces
    from core.shell.evaluation import evaluate

    ev = evaluate(preset("study-1-20-course-first"), compute="form")
    assert ev.result is not None and ev.model is not None
    assert ev.result.converged, ev.result.message
    x, net = ev.result.nodes, ev.model.network
    lam = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)[1]
    assert lam.max() > 0.0  # the crossings bear
    for q, row in enumerate(net.contacts):
        a0, a, a1, b0, b, b1 = row
        distance = strut_distance(x, (a0, a, a1), (b0, b, b1))
        normal = float(np.cross(x[a1] - x[a0], x[b1] - x[b0]) @ (x[a] - x[b]))
        normal *= net.contact_sign[q] / float(np.linalg.norm(np.cross(x[a1] - x[a0], x[b1] - x[b0])))
        assert normal >= net.contact_gap[q] - lam[q] / net.contact_stiffness[q] - 1e-9
        assert distance >= 0.9 * net.contact_gap[q]


def test_a_two_petal_level_0_has_each_triangle_once() -> None:
    """Two petals meet on both sides of the hub; the hub wedge rotated by half a turn must not land on
    the other side's triangles (it did: every hub triangle twice, and twice its tributary width)."""
    design = preset("study-1-20-course-first")
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    tri = np.sort(net.triangles, axis=1)
    assert len(np.unique(tri, axis=0)) == len(tri)
    xy = pattern.ends
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    from scipy.spatial import Delaunay

    hull = Delaunay(xy).convex_hull
    assert area.sum() <= _hull_area(xy[np.unique(hull)]) * (1 + 1e-12)  # no triangle counted twice


def _hull_area(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(points).volume)


@pytest.mark.parametrize("name,h", [("study-1-20-wale-first", 0.005), ("pavilion-2019", 0.2)])
def test_at_a_resolution_level_the_first_strut_lies_on_the_knit(name: str, h: float) -> None:
    """With contact at a resolution level the struts' flat lines are mesh edges and each crossing a
    mesh node; that node is the first strut's crossing node, the second strut's has its own, and the
    knit along the second strut runs over the first through it."""
    design = preset(name).model_copy(update={"crossing_contact": True, "membrane_resolution": h})
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    pairs, where = crossings(pattern)
    start = pattern.ends[2 * pairs[:, 0]]
    points = start + where[:, :1] * (pattern.ends[2 * pairs[:, 0] + 1] - start)
    np.testing.assert_allclose(net.nodes[net.crossing_nodes], points, atol=1e-9 * h)
    # every strut's line is covered by mesh edges: walking the edges that lie on the line from one end
    # reaches the other
    on = {tuple(e) for e in np.sort(net.edges, axis=1)}
    for k in range(pattern.n_struts):
        a, b = pattern.ends[2 * k], pattern.ends[2 * k + 1]
        u = (b - a) / np.linalg.norm(b - a)
        rel = net.nodes - a
        t = rel @ u
        off = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
        line = np.flatnonzero((off <= 1e-9 * h) & (t >= -1e-12) & (t <= np.linalg.norm(b - a) + 1e-12))
        line = line[np.argsort(t[line])]
        assert line[0] == 2 * k and line[-1] == 2 * k + 1
        assert all(tuple(sorted((int(p), int(q)))) in on for p, q in zip(line[:-1], line[1:], strict=True))
        assert np.diff(t[line]).max() <= h * (1 + 1e-9)
    model = build_model(pattern, net, design)
    c = model.network.contacts
    assert np.array_equal(c[:, 1], net.crossing_nodes)  # the first strut's node: the membrane's
    assert np.all(c[:, 4] >= net.n_nodes)  # the second's: its own
    assert model.network.n_nodes == net.n_nodes + len(pairs)



def test_a_fine_level_meets_its_area_bound() -> None:
    """Below 1.5 cm the area bound is under 1e-4 m^2; written with an exponent ("a1.08e-05"), Triangle
    read the "e" as a switch and meshed the study at 5 mm with 480 nodes instead of about 840."""
    design = preset("study-1-20-course-first").model_copy(update={"membrane_resolution": 0.005})
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    xy, tri = net.nodes, net.triangles
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    assert area.max() <= np.sqrt(3) / 4 * 0.005**2 * (1 + 1e-9)
