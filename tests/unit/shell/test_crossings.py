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
    """The pavilion on the bar net (whose knit strips wrap over the first strut at each crossing), with and
    without crossings, on pins."""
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
    assert model.n_body == net.n_nodes + len(pairs)  # and the sockets' anchors after them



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


def test_on_the_triangles_each_crossing_is_a_contact_and_each_socket_holds_its_first_segment() -> None:
    """The preset (triangles, sockets) with crossing contact: a contact and two hinges per unit, then the nine
    sockets, each turning its foot's segment up to the strut's crossing node (the tube below the crossing)."""
    design = preset("pavilion-2019").model_copy(update={"crossing_contact": True})
    pattern = strut_pattern(design)
    model = build_model(pattern, cable_net(pattern, design), design)
    net = model.network
    assert model.triangles and len(net.contacts) == len(crossings(pattern)[0]) == 45
    assert len(net.hinges) == 2 * 45 + len(pattern.feet) and model.n_anchors == len(pattern.feet)
    edges = {tuple(sorted(e)) for e in net.edges.tolist()}
    for anchor, foot, top in net.hinges[model.sockets]:
        assert anchor >= model.n_body and (min(foot, top), max(foot, top)) in edges
        mine = model.crossing_node[model.crossing_strut == foot // 2]
        assert top in mine  # the crossing node, not the far end: a strut that bends there
    # the contacts are as stiff as half the shortest strut (EA / L), not the engine's hundredfold default
    assert net.contact_stiffness == pytest.approx(design.strut_section.ea / (0.5 * pattern.physical_length.min()))


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> float:
    """Least distance of two segments on a 2001-point grid along one, exactly along the other."""
    d = q1 - q0
    best = np.inf
    for s in np.linspace(0.0, 1.0, 2001):
        p = p0 + s * (p1 - p0)
        t = np.clip((p - q0) @ d / (d @ d), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(p - (q0 + t * d))))
    return best


def test_laps_are_the_struts_that_pass_within_a_gap_and_a_half_the_outer_one_first() -> None:
    """Four struts over a dome's top (the membrane's normal +z): 0 and 1 pass 5 mm apart, 1 above at mid-span and
    0 at a quarter of its length; 0 and 2 are an excluded pair (a unit's own crossing); 3 passes 30 mm from the
    others (more than 1.5 gaps of 14 mm). Checked against a brute-force distance."""
    from core.shell.crossings import find_laps

    gap = 0.014
    ends = np.array([[-0.25, 0, 0], [0.75, 0, 0],  # 0 along x; its quarter point at the origin
                     [0, -0.5, 0.005], [0, 0.5, 0.005],  # 1 along y, 5 mm above 0 at its middle
                     [0, -0.3, -0.005], [0.2, 0.3, -0.005],  # 2 crosses 0 below it (excluded)
                     [0.5, -0.5, 0.04], [0.5, 0.5, 0.04]])  # 3 far above
    up = np.tile([0.0, 0.0, 1.0], (8, 1))
    laps = find_laps(ends, 4, gap, np.array([[0, 2]]), up)
    assert laps.pairs.tolist() == [[1, 0]]  # 1 is the outer: first
    assert laps.where[0] == pytest.approx([0.5, 0.25], abs=1e-12)
    assert laps.distance[0] == pytest.approx(_segment_distance(ends[0], ends[1], ends[2], ends[3]), abs=1e-6)
    assert laps.distance[0] == pytest.approx(0.005, abs=1e-12)
    assert min(_segment_distance(ends[6], ends[7], ends[2 * k], ends[2 * k + 1]) for k in range(3)) > 1.5 * gap
    # the sign puts the first (1, along y) on the side sign (u x w) of the second (0, along x): u x w = -z, 1 is up
    assert laps.sign.tolist() == [-1.0]


def test_a_contact_added_with_its_sign_is_checked() -> None:
    design = preset("pavilion-2019").model_copy(update={"crossing_contact": True})
    pattern = strut_pattern(design)
    net = build_model(pattern, cable_net(pattern, design), design).network
    row = net.contacts[:1]
    more = net.with_contacts(row, 0.014, np.array([-1.0]), 1e7)
    assert len(more.contacts) == len(net.contacts) + 1 and more.contact_sign[-1] == -1.0
    from core.engine.network import NetworkError

    with pytest.raises(NetworkError, match="contact_sign"):
        net.with_contacts(row, 0.014, np.array([0.5]), 1e7)
    with pytest.raises(NetworkError, match="contact_gap"):
        net.with_contacts(row, 0.0, np.array([1.0]), 1e7)
    with pytest.raises(NetworkError, match="contact_stiffness"):
        net.with_contacts(row, 0.014, np.array([1.0]), -1.0)


def test_laps_are_refused_where_they_are_not_found() -> None:
    """The laps are found only in the physical triangles' weightless form on its feet: elsewhere a clear error
    names the field rather than a setting that does nothing."""
    with pytest.raises(ValidationError, match="crossing_laps"):  # no contact
        Design.model_validate({**preset("pavilion-2019").model_dump(), "crossing_laps": True})
    with pytest.raises(ValidationError, match="crossing_laps"):
        Design.model_validate({**preset("pavilion-2019").model_dump(), "crossing_laps": True, "crossing_contact": True,
                               "membrane_element": "bars"})
    assert Design.model_validate({**preset("pavilion-2019").model_dump(), "crossing_laps": True,
                                  "crossing_contact": True}).crossing_laps


@pytest.mark.slow
def test_the_pavilion_with_crossing_contact_stands_under_its_weight() -> None:
    """The preset's struts bearing on each other at their crossings, stuck there by the knit between them (the
    active set from the weightless form of axial struts, then gravity ramped): an equilibrium under the whole dead
    load with a positive-definite tangent and no limit point on the way, no node on the floor, every contact on its
    side to the penalty's overlap, the bent tubes (a brute-force distance of their polylines) never more than a
    fifth of a diameter into each other (the stick's spring lets a crossing slip by centimetres: 12.2 of 14 mm at
    the closest, docs/studies/structure.md), and the supports' reactions carrying the weight."""
    from core.engine.elements.contacts import contact_forces, contact_gaps
    from core.engine.mechanics import residual
    from core.shell.evaluation import evaluate

    design = preset("pavilion-2019").model_copy(update={"crossing_contact": True})
    ev = evaluate(design, compute="form")
    assert ev.result is not None and ev.model is not None
    res, model = ev.result, ev.model
    assert res.converged and res.stable, res.message
    assert res.extra["standing_load"] == 1.0 and res.extra["snaps"] == [] and ev.metrics["on_floor"] == 0
    net = model.network.with_held_contacts(res.extra["contacts_held"])  # the held ones stuck
    x = res.nodes
    lam = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)[1]
    assert lam.max() > 1.0 and np.all(lam >= 0.0)  # they bear, newtons
    gaps = contact_gaps(x, net.contacts, net.contact_gap, net.contact_sign)
    assert np.all(gaps >= -lam / net.contact_stiffness * (1 + 1e-9) - 1e-15)
    for q, row in enumerate(net.contacts):
        a0, a, a1, b0, b, b1 = row
        assert strut_distance(x, (a0, a, a1), (b0, b, b1)) >= 0.8 * net.contact_gap[q]
    r = residual(net, x)[0]
    held = net.fixed.all(axis=1)
    assert -float(r[held, 2].sum()) == pytest.approx(-float(net.loads[:, 2].sum()), rel=1e-6)
