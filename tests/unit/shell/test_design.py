"""The shell design model: pattern, cable net, fabricability, form and verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

import core.shell.evaluation as evaluate_module
from core.shell import forms
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.shell.fabrication import count_intersections, fabrication, pockets_per_course
from core.shell.model import triangle_areas
from core.shell.pattern import COURSE, WALE, strut_pattern
from core.shell.presets import PRESETS, preset


@pytest.fixture(scope="module")
def pavilion():
    return evaluate(preset("pavilion-2019-linear"))


def test_pavilion_pattern_matches_the_paper() -> None:
    """Paper Sec. 4.2: 3 petals x 15 units, 90 struts of 890 mm and 1510 / 1710 mm, 9 feet."""
    d = preset("pavilion-2019-linear")
    p = strut_pattern(d)
    assert p.n_struts == 90
    assert np.sum(p.kind == COURSE) == 45 and np.sum(p.kind == WALE) == 45
    assert set(np.round(p.physical_length[p.kind == COURSE], 6)) == {0.89}
    assert set(np.round(p.physical_length[p.kind == WALE], 6)) == {1.51, 1.71}
    for k in range(3):
        assert np.sum(p.petal == k) == 30  # 15 units a petal
    assert p.feet.size == 9
    drawn = np.linalg.norm(p.ends[1::2] - p.ends[0::2], axis=1)
    stretch = np.where(p.kind == COURSE, d.course_stretch, d.wale_stretch)
    np.testing.assert_allclose(drawn, p.physical_length / stretch, rtol=1e-12)


def test_one_petal_layout_counts_and_lengths() -> None:
    d = Design(n_petals=2, rows=2, columns=2, petal_length=2.0, row_spacing=0.5, column_spacing=0.5,
               column_offset=0.0, stagger=0.0, hub_radius=0.8, petal_base_width=1.5, petal_tip_width=1.5,
               course_strut_length=0.6, wale_strut_lengths=(0.8,), course_stretch=2.0, wale_stretch=2.0)
    p = strut_pattern(d)
    assert p.n_struts == 2 * 2 * 2 * 2
    assert np.allclose(p.drawn_length[p.kind == COURSE], 0.3)
    assert np.allclose(p.drawn_length[p.kind == WALE], 0.4)
    # unit centres of petal 0 sit on the grid: s = 1.0 -+ 0.25 from the hub edge, t = -+0.25
    centres = 0.5 * (p.ends[0::2] + p.ends[1::2])[p.petal == 0]
    assert set(np.round(centres[:, 0], 9)) == {0.8 + 0.75, 0.8 + 1.25}
    assert set(np.round(centres[:, 1], 9)) == {-0.25, 0.25}


def _segments_cross(a, b, c, d) -> bool:
    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    o1, o2, o3, o4 = orient(a, b, c), orient(a, b, d), orient(c, d, a), orient(c, d, b)
    return o1 * o2 < -1e-12 and o3 * o4 < -1e-12


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_cables_never_cross_the_gap_between_petals(name: str) -> None:
    """Independent of the filter: no cable properly crosses a petal's long side edge, and every
    pocket lies inside its petal (s in [0, L], |t| within the local half width)."""
    d = preset(name)
    p = strut_pattern(d)
    # level 0 (a resolution level meshes inside level 0's triangles: tests/unit/shell/test_resolution.py)
    net = cable_net(p, d.model_copy(update={"membrane_resolution": None}))
    sides = []
    for o in p.outlines:
        sides += [(o[0], o[1]), (o[3], o[2])]
    for i, j in net.edges:
        for c, e in sides:
            assert not _segments_cross(p.ends[i], p.ends[j], c, e), (i, j)
    for k, axis in enumerate(p.axes):
        ends = p.ends[p.end_petal == k]
        s = ends @ axis - d.hub_radius
        t = ends @ np.array([-axis[1], axis[0]])
        half = 0.5 * (d.petal_base_width + (d.petal_tip_width - d.petal_base_width) * s / d.petal_length)
        assert np.all((s >= -1e-9) & (s <= d.petal_length + 1e-9) & (np.abs(t) <= half + 1e-9))
    # the petals are joined: some cables link neighbours, across the hub
    petal_of = p.end_petal
    assert np.any(petal_of[net.edges[:, 0]] != petal_of[net.edges[:, 1]])


def test_pocket_counting_on_constructed_intervals() -> None:
    ranges = np.array([[0.0, 1.0], [0.5, 1.5], [2.0, 3.0]])
    # line 0.5 runs through pocket 0, line 1.0 through pocket 1: two intersections
    assert count_intersections(ranges) == 2
    assert pockets_per_course(ranges) == 2
    aligned = np.array([[0.0, 1.0], [0.0, 1.0], [1.0, 2.0]])
    assert count_intersections(aligned) == 0  # shared or touching edges cross nothing
    assert pockets_per_course(aligned) == 2
    assert pockets_per_course(np.array([[0.0, 3.0], [1.0, 2.0], [1.5, 2.5]])) == 3


def test_pocket_counting_on_a_constructed_layout() -> None:
    """One unit, no rotation: the course strut's two pockets share courses, the wale strut's two
    pockets lie above and below: 2 per course, no intersection. Two columns side by side with
    no offset put 4 pockets on the course strut's courses."""
    kw = dict(n_petals=2, rows=1, columns=1, petal_length=1.0, row_spacing=0.5, hub_radius=0.8,
              petal_base_width=1.2, petal_tip_width=1.2, course_strut_length=0.8, wale_strut_lengths=(0.8,),
              course_stretch=2.0, wale_stretch=2.0, cross_angle=0.0, stagger=0.0, column_offset=0.0)
    one = Design(**kw)
    f = fabrication(strut_pattern(one), one)
    assert (f.max_pockets_per_course, f.pocket_intersections) == (2, 0)
    two = Design(**{**kw, "columns": 2, "column_spacing": 0.5})
    f = fabrication(strut_pattern(two), two)
    assert f.max_pockets_per_course == 4 and not f.fabricable
    assert "max_pockets_per_course 4 exceeds the carrier limit 2" in f.reasons[0]


def test_pavilion_rebuilt_within_the_published_ranges(pavilion) -> None:
    """shared/reference/pavilion-2019-linear.md: about 4 m (paper) to 4.5 m (lab) across, 3 m high,
    entrance at least 2.5 m, 9 feet, petals within the 1.25 m bed, 2 pockets a course, 6 sections."""
    m = pavilion.metrics
    assert m["verdict"] == "form only" and m["feasible"] is False, pavilion.reasons  # the sketch model
    assert 3.8 <= m["footprint_diameter"] <= 4.7
    assert 2.7 <= m["apex_height"] <= 3.3
    assert len(m["opening_heights"]) == 3 and min(m["opening_heights"]) >= 2.5
    assert m["petal_width"] <= 1.25
    assert m["max_pockets_per_course"] <= 2
    assert m["n_knit_sections"] == 6
    assert m["n_struts"] == 90 and m["n_feet"] == 9
    assert m["stable"] is True and m["above_ground"] is True


def test_plan_and_openings_are_reported_as_a_builder_measures_them(pavilion) -> None:
    """The feet stand on a 4.63 m circle but the shell overhangs them to 5.44 m (the design model's own
    measurement of this form); an opening's clear width at head height is at most the span between
    its feet, and zero where the crown is lower than the head."""
    m = pavilion.metrics
    assert m["overhang_diameter"] == pytest.approx(5.44, abs=0.01)
    assert m["overhang_diameter"] > m["footprint_diameter"]
    for clear, span in zip(m["opening_clear_widths"], m["opening_widths"], strict=True):
        assert 0.0 < clear <= span
    low = evaluate(Design(**{**PRESETS["pavilion-2019-linear"], "head_height": 3.0}), compute="form").metrics
    assert low["min_opening_height"] < 3.0 and low["min_opening_clear_width"] == 0.0


def test_form_has_the_design_symmetry(pavilion) -> None:
    x = pavilion.result.nodes
    n = pavilion.design.n_petals
    per = len(x) // n
    c, s = math.cos(2 * math.pi / n), math.sin(2 * math.pi / n)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    for k in range(n):
        np.testing.assert_allclose(x[k * per:(k + 1) * per] @ rot.T, x[((k + 1) % n) * per:((k + 1) % n + 1) * per],
                                   atol=1e-6)
    h = pavilion.metrics["opening_heights"]
    assert max(h) - min(h) < 1e-5


def test_same_parameters_same_form() -> None:
    a = evaluate(preset("study-1-10"))
    b = evaluate(preset("study-1-10"))
    assert a.metrics == {**b.metrics, "solve_ms": a.metrics["solve_ms"]}
    assert np.array_equal(a.result.nodes, b.result.nodes)


def test_compute_only_what_is_asked(monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("not needed for this request")

    monkeypatch.setattr(evaluate_module, "cable_net", boom)
    monkeypatch.setattr(forms, "solve", boom)
    d = preset("pavilion-2019-linear")
    flat = evaluate(d, compute=Compute.PATTERN)
    assert flat.fabrication is None and flat.result is None and flat.metrics["n_struts"] == 90
    fab = evaluate(d, compute="fabrication")
    assert fab.cable_net is None and fab.result is None
    assert fab.metrics["n_knit_sections"] == 6 and "apex_height" not in fab.metrics
    with pytest.raises(AssertionError, match="not needed"):
        evaluate(d, compute=Compute.FORM)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"n_petals": 0}, "n_petals"),
        ({"n_petals": 9}, "n_petals"),
        ({"wale_stretch": 0.9}, "wale_stretch"),
        ({"course_strut_length": -1.0}, "course_strut_length"),
        ({"wale_strut_lengths": (30.0,)}, "wale_strut_lengths"),
        ({"petal_length": 0.5}, "wale_strut_lengths"),  # struts longer than the petal
        ({"column_spacing": 0.6}, "column_spacing"),  # pockets outside the outline
        ({"colour": "red"}, "colour"),
        ({"machine": {"bed_width": -1}}, "bed_width"),
    ],
)
def test_bad_designs_name_the_field(change: dict, field: str) -> None:
    with pytest.raises(ValidationError) as info:
        Design(**{**PRESETS["pavilion-2019-linear"], **change})
    assert field in str(info.value)


@st.composite
def designs(draw):
    base = dict(PRESETS["pavilion-2019-linear"])
    for name, lo, hi in (("wale_stretch", 1.7, 2.4), ("course_stretch", 1.7, 2.4),
                         ("footprint_contraction", 0.4, 0.9), ("cable_ea", 1e3, 2e5),
                         ("cross_angle", -15.0, 15.0), ("column_offset", 0.0, 1.0), ("anisotropy", 1.0, 5.0)):
        base[name] = draw(st.floats(lo, hi))
    base["n_petals"] = draw(st.integers(2, 3))
    try:
        return Design(**base)
    except ValidationError:
        return Design(**PRESETS["pavilion-2019-linear"])


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(design=designs())
def test_every_design_gets_a_full_score_card_or_reasons(design: Design) -> None:
    ev = evaluate(design)
    m = ev.metrics
    for key in ("apex_height", "footprint_diameter", "min_opening_height", "curvature_wale", "curvature_course",
                "max_strut_compression", "max_cable_tension", "membrane_area", "petal_width", "residual_rel"):
        assert m[key] is not None and math.isfinite(m[key]), key
    assert len(m["opening_heights"]) == design.n_petals
    # a form-stage evaluation makes no structural verdict: it passes as "form only", never "feasible"
    assert m["verdict"] in ("form only", "infeasible") and m["feasible"] is False
    if m["verdict"] == "form only":
        assert not ev.reasons and m["converged"] and m["stable"] and m["fabricable"]
    else:
        assert ev.reasons


def test_feet_stand_on_the_footprint_radius() -> None:
    ev = evaluate(Design(**{**PRESETS["pavilion-2019-linear"], "footprint_radius": 2.1}), compute="form")
    feet = ev.model.network.nodes[ev.pattern.feet]
    np.testing.assert_allclose(np.linalg.norm(feet[:, :2], axis=1), 2.1, rtol=1e-12)
    assert ev.metrics["footprint_diameter"] == pytest.approx(4.2, rel=1e-12)


def test_self_weight_loads_add_up_to_the_weight() -> None:
    """Struts: length x mass per length; membrane: flat area of its triangles x mass per area."""
    d = Design(**{**PRESETS["pavilion-2019-linear"], "self_weight": True, "strut_mass_per_length": 0.12,
                  "membrane_mass_per_area": 0.35})
    ev = evaluate(d)
    p, net = ev.pattern, ev.cable_net
    xy = p.ends
    a, b, c = xy[net.triangles[:, 0]], xy[net.triangles[:, 1]], xy[net.triangles[:, 2]]
    u, v = b - a, c - a
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum()
    mass = d.strut_mass_per_length * p.physical_length.sum() + d.membrane_mass_per_area * area
    assert ev.model.network.loads[:, 2].sum() == pytest.approx(-9.80665 * mass, rel=1e-12)
    assert np.all(ev.model.network.loads[:, :2] == 0.0)
    assert ev.metrics["converged"], ev.reasons
    weightless = evaluate(Design(**{**PRESETS["pavilion-2019-linear"], "self_weight": False}))
    assert ev.metrics["apex_height"] < weightless.metrics["apex_height"]


def test_self_weight_is_on_by_default_from_the_materials() -> None:
    """Unset, a shell carries its weight: the carbon tubes' mass per length (sleeves included) and
    the knit's areal mass, whatever the membrane model."""
    d = preset("pavilion-2019-linear")
    assert d.self_weight is None and d.weighted
    ev = evaluate(d)
    p = ev.pattern
    area = triangle_areas(p.ends, ev.cable_net.triangles).sum()
    s = d.strut_section
    tube = np.pi / 4 * (s.outer_diameter**2 - (s.outer_diameter - 2 * s.wall) ** 2) * s.density
    mass = tube * p.physical_length.sum() + s.sleeve_mass * p.n_struts + d.knit.areal_mass * area
    assert ev.model.network.loads[:, 2].sum() == pytest.approx(-9.80665 * mass, rel=1e-12)
