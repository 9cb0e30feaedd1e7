"""The knit graded by region (issue 36, item 1): bands of a petal knitted in another yarn or stitch. Each zone's
triangles carry its knit's curves and strengths, its yarn's mass is what the knit plan knits, its stitches have a
carrier of their own; without zones everything is today's, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from core.engine.mechanics import residual
from core.knit.plan import ZONE, knit_plan
from core.shell.cable_net import cable_net
from core.shell.design import Design
from core.shell.model import band_area, build_model, dead_load, triangle_zones
from core.shell.pattern import petal_piece, strut_pattern
from core.shell.presets import preset

DOUBLED = {"start": 0.25, "end": 0.55, "knit": {"plies": 2.0}, "yarn": "body yarn doubled"}
FINE = {"start": 0.7, "end": 1.0, "knit": {"strength_wale": 2000.0, "strength_course": 1000.0}, "denier": 300.0,
        "stitch": "single_jersey", "yarn": "300D spandex-polyester"}


def _zoned(*zones: dict, **more: object) -> Design:
    return Design(**{**preset("pavilion-2019").model_dump(), "knit_zones": zones, **more})


def test_a_zone_of_the_body_knit_is_the_design_without_zones() -> None:
    """A zone over the whole petal in the body's own knit and yarn: the same membrane laws, loads and residual at
    any configuration (to round-off: the dead load is summed by zones)."""
    base = preset("pavilion-2019")
    same = _zoned({"start": 0.0, "end": 1.0, "knit": base.knit.model_dump()})
    pattern = strut_pattern(base)
    net = cable_net(pattern, base)
    a, b = build_model(pattern, net, base), build_model(pattern, net, same)
    assert triangle_zones(net, same).max() == 1 and triangle_zones(net, base).max() == 0
    np.testing.assert_allclose(b.network.loads, a.network.loads, rtol=1e-12, atol=1e-15)
    x = a.network.nodes + np.random.default_rng(1).normal(scale=0.05, size=a.network.nodes.shape)
    np.testing.assert_allclose(residual(b.network, x)[0], residual(a.network, x)[0], rtol=0, atol=1e-9)


def test_each_triangle_takes_the_knit_of_the_band_its_centroid_lies_in() -> None:
    design = _zoned(DOUBLED, FINE)
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    zone = triangle_zones(net, design)
    centroid = net.nodes[net.triangles].mean(axis=1)
    # by hand: the petal whose axis the centroid lies nearest, the distance along it from the hub edge
    along = (centroid @ pattern.axes.T).max(axis=1) - design.hub_radius
    u = along / design.petal_length
    inside = (u >= 0.25) & (u < 0.55), (u >= 0.7) & (u < 1.0)
    np.testing.assert_array_equal(zone == 1, inside[0])
    np.testing.assert_array_equal(zone == 2, inside[1])
    model = build_model(pattern, net, design)
    table = model.network.membrane_table
    np.testing.assert_array_equal(table[:, 0], 3 * zone)  # the wale law of each triangle's own knit


def test_the_dead_load_is_the_knit_plans_yarn_zone_by_zone() -> None:
    design = _zoned(DOUBLED, FINE)
    pattern = strut_pattern(design)
    dead = dead_load(pattern, design)
    plan = knit_plan(pattern, design)
    grams = plan.estimates()["total"]["yarn_g"]
    assert set(grams) == {"body", "pocket", "waste", "zone-1", "zone-2"}
    assert dead.body_yarn == pytest.approx(grams["body"] / 1000, rel=0.03)
    assert dead.zone_yarns[0] == pytest.approx(grams["zone-1"] / 1000, rel=0.05)
    assert dead.zone_yarns[1] == pytest.approx(grams["zone-2"] / 1000, rel=0.03)
    # by hand: the doubled band weighs twice the body's stitch over its area, the fine one 300/550 of it
    m = design.machine
    stitch = m.loop_length * m.body_denier / 9e6 / (m.course_height * m.wale_width)  # kg/m^2 of body knit
    band = 3 * band_area(petal_piece(design), 0.25 * design.petal_length, 0.55 * design.petal_length)
    assert dead.zone_yarns[0] == pytest.approx(2 * stitch * band, rel=0.05)
    base = dead_load(pattern, preset("pavilion-2019"))
    assert dead.total - base.total == pytest.approx(dead.knit - base.knit, rel=1e-12)
    model = build_model(pattern, cable_net(pattern, design), design)
    assert model.node_mass is not None and float(model.node_mass.sum()) == pytest.approx(dead.total, rel=1e-12)
    # the zones' stitches are drawn in whole courses, each in its zone's code, on their own carriers
    petal = [s for s in plan.sections if s.petal == 0]
    assert {ZONE, ZONE + 1} <= {int(c) for s in petal for c in np.unique(s.map)}
    assert {6: "zone-1", 7: "zone-2"}.items() <= {c: y for s in petal for c, y in s.carriers.items()}.items()
    for section in petal:
        for row in section.map:
            knits = {int(c) for c in np.unique(row)} & {1, ZONE, ZONE + 1}
            assert len(knits) <= 1  # no course mixes two knits: a yarn change between courses
    assert "zone 2: single jersey, 300D spandex-polyester (300D x 1)" in petal[-1].legend.values()


def test_a_zones_strength_is_its_triangles_capacity() -> None:
    from core.shell.structure import _Checks

    design = _zoned(FINE)
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    checks = _Checks(design, pattern, net, build_model(pattern, net, design))
    zone = triangle_zones(net, design)
    wale, course = checks.tri_strength
    assert set(wale[zone == 1]) == {2000.0} and set(course[zone == 1]) == {1000.0}
    assert set(wale[zone == 0]) == {design.knit.strength_wale}


@pytest.mark.parametrize(("zones", "more", "says"), [
    ((DOUBLED, {**FINE, "start": 0.5}), {}, "knit_zones: zones 0 [0.25, 0.55) and 1 (from 0.5) overlap"),
    ((DOUBLED,), {"membrane_element": "bars"}, "knit_zones: needs membrane_model 'physical'"),
    ((DOUBLED, FINE, {**FINE, "start": 0.6, "end": 0.7}, {**FINE, "start": 0.0, "end": 0.1}),
     {"machine": {"carriers": 8}}, "knit_zones: 4 zones need a carrier each, 9 carriers"),
    (({**DOUBLED, "end": 0.2},), {}, "end: 0.2 must be after start 0.25"),
])
def test_zones_out_of_their_limits_name_the_field(zones: tuple, more: dict, says: str) -> None:
    with pytest.raises(ValidationError) as info:
        _zoned(*zones, **more)
    assert says in str(info.value)


@pytest.mark.slow
def test_a_stiffer_outer_zone_changes_the_form_and_adds_its_yarns_weight() -> None:
    """The weightless pavilion with its outer half knitted in the body yarn tripled: another equilibrium (the
    outer knit resists the struts' stretch three times as much), and a dead load heavier by the yarn added."""
    from core.shell.evaluation import evaluate
    from core.types import GRAVITY

    base = Design(**{**preset("pavilion-2019").model_dump(), "self_weight": False})
    zoned = Design(**{**base.model_dump(), "knit_zones": ({"start": 0.5, "end": 1.0, "knit": {"plies": 3.0}},)})
    a, b = evaluate(base, compute="form"), evaluate(zoned, compute="form")
    assert a.result is not None and b.result is not None and a.result.converged and b.result.converged
    moved = np.linalg.norm(b.result.nodes - a.result.nodes, axis=1).max()
    assert moved > 0.01, moved
    pattern = strut_pattern(base)
    extra = dead_load(pattern, zoned).total - dead_load(pattern, base).total
    assert 3.0 < extra < 4.0  # two more plies over about 46 % of 3.9 kg of body yarn
    assert b.metrics["dead_load"] - a.metrics["dead_load"] == pytest.approx(GRAVITY * extra, rel=1e-9)


def test_a_zones_fields_are_campaign_variables() -> None:
    from core.explore.objective import apply_point, bounds_of, point_of

    params = _zoned(DOUBLED).model_dump()
    assert bounds_of("knit_zones[0].knit.plies") == (1.0, 8.0, False)
    assert bounds_of("knit_zones[0].start") == (0.0, 1.0, False)
    assert point_of(params, ["knit_zones[0].knit.plies", "knit_zones[0].end"]) == {
        "knit_zones[0].knit.plies": 2.0, "knit_zones[0].end": 0.55}
    assert point_of(params, ["knit_zones[1].start"]) is None and point_of(params, ["knit_zones[0].denier"]) is None
    moved = Design(**apply_point(params, {"knit_zones[0].knit.plies": 3.0, "knit_zones[0].start": 0.2}))
    assert moved.knit_zones[0].knit.plies == 3.0 and moved.knit_zones[0].start == 0.2
    assert moved.knit_zones[0].yarn == "body yarn doubled"  # the rest of the zone as it was
    for name in ("knit_zones[0].stitch", "knit_zones[0].yarn.plies"):
        with pytest.raises(KeyError):
            bounds_of(name)
    with pytest.raises(ValueError, match="past the end of the base design's knit_zones"):
        apply_point(params, {"knit_zones[2].start": 0.1})


def test_a_programs_yarn_headers_name_the_profiles_deniers_and_the_knits_plies() -> None:
    """The knitout header's yarn field is size-plies colour: the body doubled says 550-2, a 300-denier zone 300-1,
    a profile's other pocket yarn its denier (they were written as the defaults whatever the design)."""
    from core.knit.knitout import knitout

    design = _zoned(FINE, knit={**preset("pavilion-2019").knit.model_dump(), "plies": 2.0},
                    machine={**preset("pavilion-2019").machine.model_dump(), "pocket_denier": 400.0})
    plan = knit_plan(strut_pattern(design), design)
    text = knitout(plan.sections[-1], design.machine).text
    head = [line for line in text.splitlines()[:20] if line.startswith(";;Yarn-")]
    assert ";;Yarn-1: 550-2 body" in head and ";;Yarn-4: 400-1 pocket" in head and ";;Yarn-6: 300-1 zone1" in head
