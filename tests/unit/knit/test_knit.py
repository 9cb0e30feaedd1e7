"""Knit plan: the stitch map against the flat geometry (computed here from the design's own
numbers), sections within the bed, carriers within the profile, the pavilion's published facts."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from core.knit.export import export_files
from core.knit.plan import BODY, FABRIC, POCKET, REINFORCEMENT, WASTE, KnitPlanError, knit_plan, section_names
from core.shell.design import Design
from core.shell.fabrication import count_overlaps
from core.shell.pattern import strut_pattern
from core.shell.presets import PRESETS, preset

PLAN_PRESETS = ["pavilion-2019-linear", "four-petal", "study-1-10"]


@pytest.fixture(scope="module", params=PLAN_PRESETS)
def planned(request):
    design = preset(request.param)
    pattern = strut_pattern(design)
    return design, pattern, knit_plan(pattern, design)


def _half_width(design: Design, s: float) -> float:
    """The knit piece's half width at s (hub triangle below 0, trapezoid above), by hand."""
    hb, tb, hub = design.petal_base_width / 2, design.petal_tip_width / 2, design.hub_radius
    if s < 0:
        return hb * (s + hub) / hub
    return hb + (tb - hb) * s / design.petal_length


def test_outline_matches_the_flat_petal_within_one_stitch(planned) -> None:
    design, _, plan = planned
    m = design.machine
    for p, (s0, t0) in enumerate(plan.petal_grids):
        rows = [s for s in plan.sections if s.petal == p and s.strip == 0]
        checked = 0
        for sec in rows:
            for r in range(0, sec.height, 7):
                row = sec.map[r]
                course = sec.courses[0] + r
                s = s0 + (course + 0.5) * m.course_height
                if not (-design.hub_radius < s < design.petal_length):
                    continue
                fabric = np.flatnonzero(np.isin(row, FABRIC))
                if fabric.size == 0 or row[fabric[0]] != BODY or row[fabric[-1]] != BODY:
                    continue  # a pocket reaches past the outline on this course
                half = _half_width(design, s)
                lo = (-half - t0) / m.wale_width - sec.needles[0]
                hi = (half - t0) / m.wale_width - sec.needles[0]
                assert abs(fabric[0] - lo) <= 1.0 and abs(fabric[-1] + 1 - hi) <= 1.0, (sec.name, r)
                checked += 1
        assert checked > 20


@pytest.mark.slow
def test_pocket_centres_land_on_strut_ends_within_one_stitch(planned) -> None:
    design, pattern, plan = planned
    m = design.machine
    n = design.n_petals
    assert len(plan.pockets) == 2 * pattern.n_struts  # every strut end has its pocket
    for idx, pk in enumerate(plan.pockets):  # tube ids are the pockets' indices
        theta = 2 * math.pi * pk.petal / n
        x, y = pattern.ends[pk.end]
        s = x * math.cos(theta) + y * math.sin(theta) - design.hub_radius
        t = -x * math.sin(theta) + y * math.cos(theta)
        s0, t0 = plan.petal_grids[pk.petal]
        cells = set()  # the whole tube, over the sections its petal was cut into
        for sec in plan.sections:
            if sec.petal == pk.petal:
                rows, cols = np.nonzero(sec.tube == idx)
                cells |= set(zip((rows + sec.courses[0]).tolist(), (cols + sec.needles[0]).tolist(), strict=True))
        assert cells, f"strut end {pk.end} has no tube"
        c, k = np.array(sorted(cells), dtype=float).mean(axis=0) + 0.5
        assert abs(c - (s - s0) / m.course_height) <= 1.0 and abs(k - (t - t0) / m.wale_width) <= 1.0
        assert pk.section in {sec.name for sec in plan.sections if sec.petal == pk.petal}


def test_sections_fit_the_bed_and_the_data_limit(planned) -> None:
    design, pattern, plan = planned
    m = design.machine
    assert section_names(pattern, design) == [s.name for s in plan.sections]  # named without drawing
    for sec in plan.sections:
        assert sec.width <= m.usable_needles and sec.height <= m.courses_per_section
        assert set(np.unique(sec.map)) <= {WASTE, BODY, REINFORCEMENT, POCKET}


def test_no_course_needs_more_pocket_carriers_than_the_profile(planned) -> None:
    design, _, plan = planned
    for sec in plan.sections:
        for r in range(sec.height):
            patches = np.unique(sec.region[r][sec.region[r] >= 0])
            carriers = [sec.patch_carriers[int(g)] for g in patches]
            assert len(patches) <= design.machine.pockets_per_course
            assert len(set(carriers)) == len(carriers)  # two patches of one course never share a carrier
            assert all(sec.carriers[c] == "pocket" for c in carriers)


def test_too_many_pockets_on_a_course_names_section_course_and_pockets() -> None:
    design = Design(**{**PRESETS["pavilion-2019-linear"], "machine": {"pockets_per_course": 1}})
    with pytest.raises(KnitPlanError) as info:
        knit_plan(strut_pattern(design), design)
    message = str(info.value)
    assert "petal-1-upper" in message and "course" in message and "strut end" in message
    assert "pockets_per_course" in message


@pytest.mark.slow
def test_pavilion_manifest_matches_the_paper() -> None:
    design = preset("pavilion-2019-linear")
    files, manifest = export_files(design, {"manifest"}, name="pavilion-2019-linear")
    info = json.loads(files["manifest.json"])
    assert info == json.loads(json.dumps(manifest))
    assert [s["name"] for s in info["sections"]] == [f"petal-{p}-{b}" for p in (1, 2, 3) for b in ("upper", "lower")]
    assert len(info["pockets"]) == 180  # 90 struts, a pocket at each end (paper Sec. 4.2)
    assert sum(s["pockets"] for s in info["sections"]) >= 180
    assert all(s["knitout"]["tubes"] == s["pockets"] for s in info["sections"])
    assert all(s["width_mm"] <= 1250 for s in info["sections"])  # the usable bed (paper Sec. 2.2)
    hours = info["estimates"]["total"]["machine_time_h"]
    assert 27 <= hours <= 33  # the paper's ~30 h for 6 sections, on which the default is calibrated
    assert "30 h" in info["estimates"]["machine_time_model"] and "calibrated" in info["estimates"]["machine_time_model"]
    darts = [s for s in info["seams"] if s["kind"] == "dart"]
    cuts = [s for s in info["seams"] if s["kind"] == "cut"]
    assert len(darts) == 3 and len(cuts) == 3
    assert all(abs(s["length_m"] - math.hypot(design.hub_radius, design.petal_base_width / 2)) < 1e-3 for s in darts)


def test_overlap_count_against_hand_geometry() -> None:
    """Two unit squares a gap g apart overlap (within the clearance) iff g < clearance; a square
    turned 45 degrees with its corner at distance d from a square's side likewise."""
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    for gap, expected in ((0.2, 0), (0.05, 1), (-0.3, 1)):
        assert count_overlaps(np.stack([square, square + [1 + gap, 0]]), 0.1) == expected
    h = math.sqrt(0.5)
    diamond = np.array([[0, -h], [h, 0], [0, h], [-h, 0]])  # corner at x = -h
    for d, expected in ((0.15, 0), (0.05, 1)):
        assert count_overlaps(np.stack([square, diamond + [1 + d + h, 0.5]]), 0.1) == expected


def test_overlapping_pockets_make_a_design_unfabricable() -> None:
    from core.shell.fabrication import fabrication

    big = Design(**{**PRESETS["pavilion-2019-linear"], "machine": {"pocket_length": 0.2, "pocket_width": 0.2}})
    fab = fabrication(strut_pattern(big), big)
    assert fab.pocket_overlaps > 0 and not fab.fabricable and any("pocket_overlaps" in r for r in fab.reasons)
    with pytest.raises(KnitPlanError, match="overlap"):
        knit_plan(strut_pattern(big), big)
