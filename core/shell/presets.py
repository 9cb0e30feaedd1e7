"""Named complete designs. Every value the paper does not publish is chosen here with its reason.

``pavilion-2019-linear`` rebuilds the IASS Form&Force Expo 2019 pavilion (paper Sec. 4.2,
shared/reference/pavilion-2019.md): 3 petals x 15 units (5 rows x 3 columns), 90 struts of
0.89 m (course-wise) and 1.51 / 1.71 m (wale-wise), 9 feet (the outer wale strut ends, 3 a
petal), petal width within the 1.25 m bed. The strut layout, outline, stiffnesses and foot
positions are not published: they were calibrated (a seeded random search over the layout and
material parameters, scored on the published figures: about 4 to 4.5 m across, 3 m high,
openings of at least 2.5 m, at most 2 pockets a course, 6 knit sections) as the authors
calibrated Kangaroo against scans of their models.
"""

from __future__ import annotations

from typing import Any

from core.shell.design import Design

__all__ = ["PRESETS", "preset"]

PAVILION: dict[str, Any] = dict(
    # published (paper Sec. 4.2)
    n_petals=3, rows=5, columns=3,  # 15 units a petal; 3 wale struts in the outer row -> 9 feet
    course_strut_length=0.89, wale_strut_lengths=(1.51, 1.71),  # cycled over the 3 columns
    # the paper's range is 1.7-2.4x; more wale-wise than course-wise stretch rose higher (Fig. 5)
    course_stretch=1.9, wale_stretch=2.0,
    # calibrated layout (not published; Fig. 11 only): at most 2 pockets a course, no overlapping
    # pockets, 6 sections, valid over stretches of 1.7-2.4x course-wise and 1.9-2.4x wale-wise
    # (python -m benchmarks.calibrate --n 20000 --seed 1)
    petal_length=3.157, petal_base_width=1.1, petal_tip_width=1.2, hub_radius=0.72,
    row_spacing=0.5487, column_spacing=0.2560, column_offset=0.5285, stagger=0.2908, cross_angle=-17.379,
    # calibrated supports and materials: the feet stand at 0.6 of their flat radius; the
    # membrane is modelled 20x softer than the carbon tubes (EA about 2 MN for a 14 mm tube)
    # and 3x stiffer wale-wise than course-wise (knit anisotropy, Sec. 2.1)
    footprint_contraction=0.6, cable_ea=1.0e5, anisotropy=3.0, strut_ea=2.0e6,
    # a small symmetric lift: larger ones let the form break its 3-fold symmetry
    upward_bias=0.3,
)

_STUDY_SCALE = 0.1
PAVILION_HEAD = 2.0
"""m: the height at which the pavilion's openings' clear width is reported."""

PAVILION_PHYSICAL: dict[str, Any] = {
    # the same layout with the physical model: 14 mm carbon tubes, the assumed piquet lacoste
    # J-curve shared to the net by tributary width, self-weight on (core.shell.materials); the
    # abstract stiffnesses above no longer apply. It does not stand: see docs/studies/structure.md.
    **PAVILION, "membrane_model": "physical", "required_opening_height": 2.5,
    # the nine feet in 3D-printed conical bases "further weighted down" (Sec. 4.2): sockets 50 mm deep in PLA,
    # each base weighted to 10 kg, 0.15 m from the foot to its edge (assumed; core.shell.materials.Footing)
    "footing": {"kind": "socket", "base_mass": 10.0},
}

STUDY_1_20: dict[str, Any] = dict(
    # The paper's 1:20 study models (Sec. 4.3, Fig. 10): 8 strut units of laser-cut acrylic struts of
    # 60 mm in a piquet lacoste knit. Published: the scale, the 8 units, the 60 mm struts, the stitch
    # pattern. Assumed: two petals of 2 x 2 units back to back across a hub panel (a 4 x 2 grid of
    # units with a wider middle, 2 feet at each end), the spacing (units 40 mm apart wale-wise, 30 mm
    # course-wise), the pavilion's stretches, and
    # the struts: 3 mm strips cut from acrylic sheet, as a round section of the same area's order
    # (E 3.2 GPa, 1190 kg/m^3, 100 MPa: PMMA datasheet values), one piece (no sleeve).
    n_petals=2, rows=2, columns=2, hub_radius=0.033, petal_length=0.08, petal_base_width=0.066,
    petal_tip_width=0.07, row_spacing=0.04, column_spacing=0.03, stagger=0.0, column_offset=0.0,
    cross_angle=0.0, course_strut_length=0.06, wale_strut_lengths=(0.06,), course_stretch=1.9,
    wale_stretch=2.0, upward_bias=0.01, min_apex_height=0.0, head_height=0.1,
    # a loose piece (no feet, no ground) whose own weight is negligible (an acrylic strut weighs
    # 0.03 N against knit tensions of newtons): only the prestress and the crossings shape it
    feet="none", self_weight=False,
    membrane_model="physical", crossing_contact=True, check_structure=False, membrane_element="bars",
    strut_section=dict(outer_diameter=0.003, wall=0.00149, youngs_modulus=3.2e9, density=1190.0,
                       compressive_strength=100e6, sleeve_knockdown=1.0, sleeve_mass=0.0),
    machine={"pocket_length": 0.002, "pocket_width": 0.0015, "pocket_clearance": 0.00025,
             "reinforcement_margin": 0.0005, "seam_allowance": 0.001},
)

STUDY_1_20_TABLE: dict[str, Any] = {
    **STUDY_1_20, "row_spacing": 0.019, "column_spacing": 0.017, "membrane_resolution": 0.005,
    "feet": "table", "self_weight": True, "table_face": "membrane",
}

PRESETS: dict[str, dict[str, Any]] = {
    "pavilion-2019-linear": PAVILION,
    "pavilion-2019": PAVILION_PHYSICAL,
    # the same petal on 4 and 5 petals: a larger hub keeps the petals from overlapping
    "four-petal": {**PAVILION, "n_petals": 4, "hub_radius": 0.9},
    "five-petal": {**PAVILION, "n_petals": 5, "hub_radius": 1.1},
    # a 1:10 study model of the pavilion: lengths x 0.1, stiffnesses x 0.01 (forces scale with
    # length squared at equal strain and pressure), pockets scaled, an equally scaled machine
    "study-1-10": {
        **PAVILION,
        **{k: PAVILION[k] * _STUDY_SCALE for k in (
            "course_strut_length", "petal_length", "petal_base_width", "petal_tip_width",
            "hub_radius", "row_spacing", "column_spacing", "upward_bias")},
        "wale_strut_lengths": tuple(v * _STUDY_SCALE for v in PAVILION["wale_strut_lengths"]),
        "cable_ea": PAVILION["cable_ea"] * _STUDY_SCALE**2,
        "strut_ea": PAVILION["strut_ea"] * _STUDY_SCALE**2,
        "min_apex_height": 0.05,
        "head_height": PAVILION_HEAD * _STUDY_SCALE,
        "machine": {"pocket_length": 0.004, "pocket_width": 0.0025, "pocket_clearance": 0.0005,
                    "reinforcement_margin": 0.0005, "seam_allowance": 0.001},
    },
    "study-1-20-course-first": {**STUDY_1_20, "insertion_order": "course_first"},
    "study-1-20-wale-first": {**STUDY_1_20, "insertion_order": "wale_first"},
    # the study as the paper measured it (docs/studies/structure.md, "On a table"): on a table, under its own
    # weight, the knit down; a 5 mm membrane (the first strut's crossing a node of the knit); the units
    # at the pavilion's ratios of unit spacing to flat strut span (0.64 wale-wise, 0.55 course-wise:
    # each strut reaching past its neighbours' ends; assumed, the models' layout is not published)
    "study-1-20-table-course-first": {**STUDY_1_20_TABLE, "insertion_order": "course_first"},
    "study-1-20-table-wale-first": {**STUDY_1_20_TABLE, "insertion_order": "wale_first"},
}


def preset(name: str) -> Design:
    """The named design; KeyError lists the names."""
    try:
        values = PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; presets: {', '.join(sorted(PRESETS))}") from None
    return Design(**values)
