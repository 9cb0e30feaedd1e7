"""The design, one validated, documented, versioned parameter model.

Flat on purpose: sweeps and campaigns address parameters by name (``wale_stretch``); only the
machine profile is a nested object. Every length is in metres, every stiffness in newtons
(axial stiffness EA: force per unit strain). ``DESIGN_VERSION`` (:mod:`core.versions`) changes whenever
a field's meaning changes.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from core.shell.materials import POCKET_YARN, Footing, KnitMaterial, KnitZone, Loads, SafetyFactors, StrutSection
from core.shell.pattern import outline_violations
from core.versions import DESIGN_VERSION

__all__ = ["DESIGN_VERSION", "Design", "MachineProfile", "resolution_level"]

MIN_RESOLUTION = 0.005
"""Finest membrane_resolution, m."""
PREFERRED_R10 = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)
"""The R10 series of preferred numbers (ISO 3:1973, ten a decade, 26 % apart, its rounded values): the levels
:func:`resolution_level` snaps to. Halving one gives another (0.2, 0.1, 0.05, 0.025, 0.0125; 0.063, 0.0315), as
the coarser levels a resolution is found through are."""
MAX_MEMBRANE_NODES = 60_000
"""Most membrane nodes a resolution level may ask for (about 3 s of form-finding a level here)."""


MAX_GRADE_TERMS = 4
"""Legendre terms at most in a gradation field (P_1 to P_4: linear to quartic over the petal)."""
MIN_GRADE, MAX_GRADE = 0.25, 4.0
MAX_KNIT_ZONES = 4
"""Zones of another yarn or stitch at most on a petal (each takes a carrier of its own)."""
"""Bounds of a gradation's factor on the strut lengths, at every unit."""


def _legendre(k: int, u: float) -> float:
    """P_k(u), by Bonnet's recursion (k + 1) P_{k+1} = (2k + 1) u P_k - k P_{k-1}."""
    prev, cur = 1.0, u
    if k == 0:
        return prev
    for n in range(1, k):
        prev, cur = cur, ((2 * n + 1) * u * cur - n * prev) / (n + 1)
    return cur


def _grade(terms: tuple[float, ...], index: int, count: int) -> float:
    """1 + sum c_k P_k(u) at the ``index``-th of ``count`` places, u from -1 to +1 (0 when there is one)."""
    if not terms:
        return 1.0
    u = 2.0 * index / (count - 1) - 1.0 if count > 1 else 0.0
    return 1.0 + sum(c * _legendre(k + 1, u) for k, c in enumerate(terms))


def resolution_level(h: float) -> float:
    """The membrane resolution level nearest ``h`` (m, in the logarithm) among the R10 preferred numbers
    (:data:`PREFERRED_R10`), at least :data:`MIN_RESOLUTION`: resolutions a few per cent apart (finer than the
    mesher's own scatter of edge lengths) name one level, and one cached export."""
    decade, step = divmod(round(10 * math.log10(max(h, MIN_RESOLUTION))), 10)
    return max(MIN_RESOLUTION, float(f"{PREFERRED_R10[step] * 10.0 ** decade:.6g}"))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MachineProfile(_Strict):
    """The knitting machine and its yarns (defaults: Shima Seiki MACH2XS 80-inch, 15 gauge; paper
    Sec. 2.2, 3; shared/reference/knitout-notes.md).

    The paper publishes the machine, the gauge, the 1.25 m usable petal width, the carrier limit
    of 2 pockets a course, the yarns and the ~30 h for 6 sections. Every other default is a
    reasoned estimate named as such in its description; all are parameters.
    """

    # needle bed -------------------------------------------------------------------------------
    gauge: int = Field(default=15, ge=3, le=18, description="needles per inch (MACH2XS: 15)")
    needle_count: int = Field(
        default=1200, ge=20, le=5000,
        description="needles per bed (an 80-inch MACH2XS at 15 needles per inch)")
    bed_width: float = Field(
        default=1.25, gt=0.01, le=5.0,
        description="usable petal width after the elastic yarn's shrinkage, m (paper Sec. 2.2)")
    edge_needles: int = Field(
        default=8, ge=0, le=200,
        description="needles kept free at each end of the bed (selvedge, carrier turnaround); not published")
    carriers: int = Field(default=10, ge=2, le=16, description="yarn carriers on the machine (MACH2XS: 10)")
    pockets_per_course: int = Field(
        default=2, ge=1, le=10,
        description="carriers threaded with the pocket yarn: each pocket a course crosses needs its "
                    "own, so this many pockets may share a course (paper Sec. 2.2: 2)")
    courses_per_section: int = Field(
        default=3000, ge=100, le=100_000,
        description="data input limit: courses one knitting program may hold (not published; chosen "
                    "so a pavilion petal with its hub triangle needs two sections, as the paper reports)")
    # pockets ----------------------------------------------------------------------------------
    pocket_length: float = Field(default=0.04, gt=0.0, le=0.5, description="pocket size along its strut, m")
    pocket_width: float = Field(default=0.025, gt=0.0, le=0.5, description="pocket size across its strut, m")
    pocket_clearance: float = Field(
        default=0.005, ge=0.0, le=0.2, description="least fabric between two pockets, m (not published)")
    reinforcement_margin: float = Field(
        default=0.01, ge=0.0, le=0.2,
        description="single-jersey reinforcement around each pocket, each side, m (not published)")
    # stitch dimensions after relaxation (one pixel of the stitch map is one body stitch) ------
    course_height: float = Field(
        default=0.00075, gt=0.0, le=0.05,
        description="body (piquet lacoste, 550D spandex-polyester) fabric length of one course after "
                    "relaxation, m (not published; about 13 courses per cm at 15 gauge)")
    wale_width: float = Field(
        default=0.0011, gt=0.0, le=0.05,
        description="body fabric width of one wale after relaxation, m (not published: the 1.693 mm "
                    "needle pitch shrunk by about 0.65, so the 1.25 m petal takes 1136 needles)")
    pocket_course_height: float = Field(
        default=0.0009, gt=0.0, le=0.05,
        description="pocket yarn (540D UHMWPE-spandex, single jersey) course length, m (not published; "
                    "the stiffer yarn shrinks less)")
    pocket_wale_width: float = Field(
        default=0.0013, gt=0.0, le=0.05, description="pocket yarn wale width, m (not published)")
    # yarns ------------------------------------------------------------------------------------
    body_denier: float = Field(default=550.0, gt=0.0, le=10_000.0, description="body yarn, g per 9000 m")
    pocket_denier: float = Field(default=540.0, gt=0.0, le=10_000.0, description="pocket yarn, g per 9000 m")
    waste_denier: float = Field(default=300.0, gt=0.0, le=10_000.0,
                                description="water-soluble waste yarn, g per 9000 m (not published)")
    loop_length: float = Field(
        default=0.0045, gt=0.0, le=0.1,
        description="yarn consumed per stitch, m (not published; about 2.7 needle pitches at 15 gauge)")
    # shaping ----------------------------------------------------------------------------------
    outside: Literal["shaping", "waste_yarn"] = Field(
        default="waste_yarn",
        description="outside the outline: 'shaping' adds and removes stitches course by course; "
                    "'waste_yarn' knits the section's full rectangle, the outside in water-soluble "
                    "waste yarn (one carrier each side) that is dissolved after knitting (paper Sec. 3.1)")
    seam_allowance: float = Field(default=0.01, ge=0.0, le=0.2,
                                  description="overlap added to each side of a section cut, m")
    # time -------------------------------------------------------------------------------------
    carriage_speed: float = Field(
        default=1.2, gt=0.0, le=5.0,
        description="carriage speed, m/s (not published; MACH2XS tops at about 1.4 m/s)")
    turnaround: float = Field(default=0.3, ge=0.0, le=60.0,
                              description="seconds per carriage turnaround (not published)")
    time_calibration: float = Field(
        default=0.701, gt=0.0, le=100.0,
        description="factor on the pass-time model (passes x (pass width / carriage_speed + turnaround)): "
                    "the pavilion's 6 generated programs make 80,103 passes, 42.8 h uncalibrated; 0.701 "
                    "puts them at the paper's ~30 h (Sec. 4.2), the one published machine time")

    @property
    def needle_pitch(self) -> float:
        """m between neighbouring needles."""
        return 0.0254 / self.gauge

    @property
    def shrinkage(self) -> float:
        """Relaxed body wale width over the needle pitch."""
        return self.wale_width / self.needle_pitch

    @property
    def usable_needles(self) -> int:
        return int(math.floor(self.bed_width / self.wale_width + 1e-9))

    @property
    def waste_carriers(self) -> int:
        return 2 if self.outside == "waste_yarn" else 0

    @model_validator(mode="after")
    def _fits(self) -> MachineProfile:
        if self.usable_needles > self.needle_count - 2 * self.edge_needles:
            raise ValueError(
                f"bed_width: {self.bed_width:.3g} m at wale_width {self.wale_width * 1e3:.3g} mm takes "
                f"{self.usable_needles} needles, more than needle_count - 2 edge_needles = "
                f"{self.needle_count - 2 * self.edge_needles}")
        need = 1 + self.waste_carriers + self.pockets_per_course
        if need > self.carriers:
            raise ValueError(
                f"carriers: {self.carriers} carriers cannot hold the body yarn, {self.waste_carriers} waste "
                f"carriers and pockets_per_course {self.pockets_per_course} pocket carriers ({need})")
        return self


class Design(_Strict):
    """A knit tensegrity shell design: pattern, struts, supports, materials, machine."""

    design_version: Literal["1"] = "1"
    # layout -------------------------------------------------------------------------------
    n_petals: int = Field(default=3, ge=2, le=8, description="petals arrayed radially")
    rows: int = Field(default=5, ge=1, le=30, description="strut units along a petal (wale-wise)")
    columns: int = Field(default=3, ge=1, le=12, description="strut units across a petal (course-wise)")
    stagger: float = Field(default=0.5, ge=0.0, le=1.0,
                           description="offset of every other row across the petal, in column spacings")
    column_offset: float = Field(
        default=0.36, ge=0.0, le=1.0,
        description="shift of each column along the petal, in row spacings (keeps pockets of "
                    "neighbouring columns off the same courses)")
    row_spacing: float = Field(default=0.62, gt=0.01, le=5.0, description="unit spacing along the petal, flat, m")
    column_spacing: float = Field(default=0.36, gt=0.01, le=5.0, description="unit spacing across the petal, flat, m")
    cross_angle: float = Field(default=0.0, ge=-45.0, le=45.0, description="rotation of each cross, degrees")
    hub_radius: float = Field(default=0.65, ge=0.0, le=5.0, description="flat radius where petals start, m")
    petal_length: float = Field(default=3.3, gt=0.05, le=30.0, description="flat petal length from the hub, m")
    petal_base_width: float = Field(default=1.1, gt=0.01, le=10.0, description="flat width at the hub end, m")
    petal_tip_width: float = Field(default=1.2, gt=0.01, le=10.0, description="flat width at the foot end, m")
    # struts -------------------------------------------------------------------------------
    course_strut_length: float = Field(default=0.89, gt=0.005, le=10.0, description="physical length, m")
    wale_strut_lengths: tuple[float, ...] = Field(
        default=(1.51, 1.71), min_length=1, max_length=12,
        description="physical lengths, m, cycled over the columns",
    )
    length_grade_rows: tuple[float, ...] = Field(
        default=(), max_length=MAX_GRADE_TERMS,
        description="strut lengths graded along the petal: coefficients c_1.. of Legendre polynomials P_1.. of a "
                    "row's place u (-1 the hub's row, +1 the outer row); each strut of the row is its kind's length "
                    "times 1 + sum c_k P_k(u) (and the column's factor). Empty: no gradation (the paper's)")
    length_grade_columns: tuple[float, ...] = Field(
        default=(), max_length=MAX_GRADE_TERMS,
        description="strut lengths graded across the petal, as length_grade_rows over a column's place v (-1 to "
                    "+1 across the petal)")
    course_stretch: float = Field(default=1.9, ge=1.0, le=3.0,
                                  description="strut length over its drawn pocket-to-pocket distance")
    wale_stretch: float = Field(default=2.0, ge=1.0, le=3.0,
                                description="strut length over its drawn pocket-to-pocket distance")
    # crossings ----------------------------------------------------------------------------
    crossing_contact: bool = Field(
        default=False,
        description="the two struts of a unit bear on each other where they cross (core.engine.elements.contacts) and "
                    "bend there (EI of strut_section with its sleeve's knock-down); false lets them pass "
                    "through each other as axial members (faster: a sweep that needs only shapes)")
    insertion_order: Literal["course_first", "wale_first"] | tuple[Literal["course_first", "wale_first"], ...] = Field(
        default="course_first",
        description="which strut of each unit goes into its pockets first and so lies on the membrane side; "
                    "one value for every unit or one per unit of a petal (rows x columns, row by row). The "
                    "pavilion's is course_first (paper Sec. 4.1). The assembly documents follow it")
    crossing_friction: Literal["stick", "none"] = Field(
        default="stick",
        description="'physical' model, triangles, with crossing_contact: 'stick', the knit sandwiched between two "
                    "tubes holds them from sliding on each other where they touch (a tangential spring, "
                    "core.shell.model.STICK_TILT); 'none', frictionless (the struts slide past each other by up to "
                    "17 cm on the pavilion, so that the contact acts between points that no longer touch)")
    crossing_friction_coefficient: float = Field(
        default=0.5, ge=0.0, le=2.0,
        description="Coulomb's coefficient of the knit sandwiched between two carbon tubes (assumed): a stuck "
                    "crossing's tangential force over mu times its normal force is its friction utilization")
    crossing_laps: bool = Field(
        default=False,
        description="'physical' model with crossing_contact, triangles, feet 'outer_row': also the laps between units "
                    "(struts of neighbouring units that pass within 1.5 crossing gaps of each other in the weightless "
                    "form of axial struts) bear on each other (core.shell.crossings.find_laps). Off by default: on the "
                    "pavilion the frictionless laps do not settle to an equilibrium (docs/studies/structure.md)")
    crossing_gap: float | None = Field(
        default=None, gt=0.0, le=0.5,
        description="least distance of crossing struts' axes, m; unset: the strut section's outer diameter "
                    "(two radii: the pockets hold the struts at their ends, nothing lies between them at the crossing)")
    # supports -----------------------------------------------------------------------------
    feet: Literal["outer_row", "table", "none"] = Field(
        default="outer_row",
        description="which strut ends stand on the ground: 'outer_row' pins the outer wale struts' outer ends; "
                    "'table': none pinned, the piece rests on the ground where it touches (a study model on a "
                    "table); 'none': a free piece, no supports and no ground (only its prestress shapes it)")
    table_face: Literal["membrane", "struts"] = Field(
        default="membrane",
        description="feet 'table' with crossing_contact: the face the piece rests on. 'membrane': as it was "
                    "assembled, the knit on the table and the struts inserted on top of it (paper Sec. 4.2); "
                    "'struts': turned over. The piece is form-found free and weightless first, then laid on "
                    "that face under its own weight")
    footing: Footing = Field(
        default_factory=lambda: Footing(),
        description="'physical' model, feet 'outer_row': how each foot stands (pin, socket or clamp) and the base it "
                    "stands in (mass, friction): the socket resists the strut's turning from the direction it was set "
                    "in (the weightless form's), the base is checked for lift, sliding and tipping in every load case")
    footprint_radius: float | None = Field(
        default=None, gt=0.0, le=50.0,
        description="radius the feet stand on, m; when set it replaces footprint_contraction")
    footprint_contraction: float = Field(
        default=0.55, gt=0.05, le=1.0, description="foot radius on the ground over its flat radius")
    upward_bias: float = Field(
        default=0.3, ge=-10.0, le=10.0,
        description="initial lift of the flat membrane at the centre, m (the seed's upward momentum: "
                    "a dome-shaped displacement that lets the shell rise rather than fold down); negative "
                    "lowers the centre (a bowl), the other way a loose piece can curl")
    min_apex_height: float = Field(default=0.5, ge=0.0, le=50.0,
                                   description="apex height below which the shell did not rise, m")
    # membrane and materials ---------------------------------------------------------------
    membrane_model: Literal["physical", "linear"] = Field(
        default="linear",
        description="'physical': struts of strut_section, the knit's non-linear tension per width shared to "
                    "the cable net by tributary width, self-weight from the materials; 'linear': the abstract "
                    "springs cable_ea / strut_ea of earlier versions (forces not physical: never structurally "
                    "sound)")
    membrane_resolution: float | None = Field(
        default=None, ge=MIN_RESOLUTION, le=5.0,
        description="'physical' model only: target edge length of the membrane's mesh, m. Unset: level 0, the "
                    "cable net on the strut ends alone (the paper's). Set: the same membrane meshed with a "
                    "quality triangulation of about this edge length (strut ends kept as nodes), form-found "
                    "through the coarser levels (each twice as coarse) that also give its discretization error")
    membrane_element: Literal["triangles", "bars"] | None = Field(
        default=None,
        description="'physical' model only: 'triangles', the knit as constant-strain triangles of tension-only "
                    "wale, course and diagonal fibre families (wrinkling as tension-field theory, the hub's darts "
                    "sewn); 'bars', the earlier net of knit strips by tributary width (for comparison). Unset: "
                    "triangles")
    strut_section: StrutSection = Field(default_factory=lambda: StrutSection())
    knit: KnitMaterial = Field(default_factory=lambda: KnitMaterial(), description="the membrane's body knit")
    knit_zones: tuple[KnitZone, ...] = Field(
        default=(), max_length=MAX_KNIT_ZONES,
        description="'physical' model, triangles: bands of each petal knitted in another yarn or stitch (their knit's "
                    "curves, strengths and mass; a carrier each), between shares of petal_length from the hub edge, "
                    "not overlapping. Empty: the body knit everywhere (the paper's)")
    pocket_yarn: KnitMaterial = Field(default_factory=lambda: POCKET_YARN, description="the pockets' knit")
    safety: SafetyFactors = Field(default_factory=lambda: SafetyFactors())
    loads: Loads = Field(default_factory=lambda: Loads())
    cable_ea: float = Field(default=4.0e3, gt=0.0, le=1e9,
                            description="'linear' model only: membrane cable stiffness, wale-wise, N")
    anisotropy: float = Field(default=2.0, ge=1.0, le=20.0,
                              description="'linear' model only: wale-wise over course-wise cable stiffness")
    strut_ea: float = Field(default=2.0e6, gt=0.0, le=1e12, description="'linear' model only: strut EA, N")
    self_weight: bool | None = Field(
        default=None,
        description="gravity on the struts and the membrane while form-finding, from the materials; unset: "
                    "on (false finds the weightless form; upward_bias stays the explicit lift)")
    strut_mass_per_length: float | None = Field(
        default=None, ge=0.0, le=100.0,
        description="'linear' model only, kg/m; unset: the strut section's, its sleeve included")
    membrane_mass_per_area: float | None = Field(
        default=None, ge=0.0, le=100.0, description="'linear' model only, kg/m^2; unset: the knit's areal mass")
    # structural verdict -------------------------------------------------------------------
    check_structure: bool | None = Field(
        default=None,
        description="the catalog's workers run the structure stage (load cases, checks, verdict) after the "
                    "form; unset: on in the physical model, off in the linear one (its forces are abstract). "
                    "A sweep that needs only shapes sets it false")
    head_height: float = Field(
        default=2.0, gt=0.0, le=50.0,
        description="height at which an opening's clear width is measured, m (a visitor's head)")
    required_opening_height: float = Field(
        default=0.0, ge=0.0, le=50.0,
        description="clear height the openings must have, m (the pavilion's: 2.5 m, paper Sec. 4)")
    max_slack_fraction: float = Field(
        default=0.25, ge=0.0, le=1.0,
        description="largest share of the membrane area with a slack (wrinkled) edge in any load case (assumed)")
    max_displacement_ratio: float = Field(
        default=0.05, gt=0.0, le=1.0,
        description="largest node displacement in a load case over the footprint diameter (assumed: span / 20 "
                    "for a lightweight pavilion)")
    min_load_factor: float = Field(
        default=2.0, ge=1.0, le=20.0,
        description="self-weight multiple the shell must carry without collapse (against near-mechanisms)")
    # machine ------------------------------------------------------------------------------
    machine: MachineProfile = Field(default_factory=lambda: MachineProfile())

    def length_factor(self, row: int, column: int) -> float:
        """The gradation's factor on the strut lengths of unit (row, column): the product of the rows' and the
        columns' fields (1 without gradation)."""
        return _grade(self.length_grade_rows, row, self.rows) * _grade(self.length_grade_columns, column,
                                                                       self.columns)

    @property
    def weighted(self) -> bool:
        """Self-weight on: as set, else on."""
        return True if self.self_weight is None else self.self_weight

    @property
    def membrane_elements(self) -> str:
        """'triangles' or 'bars': the physical model's membrane (see ``membrane_element``)."""
        return "triangles" if self.membrane_element is None else self.membrane_element

    @property
    def checks_structure(self) -> bool:
        """The structure stage is wanted: as set, or by default in the physical model."""
        return self.membrane_model == "physical" if self.check_structure is None else self.check_structure

    def first_kind(self, row: int, column: int) -> str:
        """'course' or 'wale': the strut of unit (row, column) inserted first (on the membrane side)."""
        order = self.insertion_order if isinstance(self.insertion_order, str) \
            else self.insertion_order[row * self.columns + column]
        return "course" if order == "course_first" else "wale"

    @property
    def membrane_nodes_estimate(self) -> int:
        """About how many membrane nodes ``membrane_resolution`` meshes (0 at level 0): the petals'
        flat area over the half equilateral triangle of that side each node takes, times 1.4 (the
        quality mesh's triangles come out smaller than the bound: 1.2-1.4 on the pavilion)."""
        h = self.membrane_resolution
        if h is None:
            return 0
        area = self.n_petals * self.petal_length * 0.5 * (self.petal_base_width + self.petal_tip_width)
        return int(1.4 * area / (math.sqrt(3.0) / 4.0 * h * h) / 2.0)

    @property
    def contact_gap(self) -> float:
        """m: the least distance of crossing struts' axes."""
        return self.strut_section.outer_diameter if self.crossing_gap is None else self.crossing_gap

    @model_validator(mode="after")
    def _membrane_elements(self) -> Design:
        if self.crossing_laps and not (self.crossing_contact and self.membrane_model == "physical"
                                       and self.membrane_elements == "triangles" and self.feet == "outer_row"):
            raise ValueError("crossing_laps: needs crossing_contact on the 'physical' model's triangles with feet "
                             "'outer_row' (the laps are found in the weightless form on its feet)")
        if self.footing.kind != "pin" and (self.membrane_model != "physical" or self.feet != "outer_row"):
            raise ValueError(f"footing.kind: '{self.footing.kind}' needs membrane_model 'physical' and feet "
                             f"'outer_row' (the 'linear' model's forces are abstract; a piece without feet has "
                             f"nothing to seat)")
        return self

    def zone_of(self, s: np.ndarray) -> np.ndarray:
        """The knit of points ``s`` m along their petal from its hub edge: 0 the body knit, k + 1 the zone
        ``knit_zones[k]`` (a zone holds [start, end) of petal_length; the hub, s < 0, is the body's)."""
        u = np.asarray(s, float) / self.petal_length
        out = np.zeros(u.shape, np.int64)
        for k, zone in enumerate(self.knit_zones):
            out[(u >= zone.start) & (u < zone.end) & (u >= 0.0)] = k + 1
        return out

    def knits(self) -> list[KnitMaterial]:
        """The body knit, then each zone's, plied (:meth:`KnitMaterial.plied`): indexed by :meth:`zone_of`."""
        return [self.knit.plied(), *(z.knit.plied() for z in self.knit_zones)]

    def _checked_zones(self) -> None:
        zones = self.knit_zones
        if not zones:
            return
        if self.membrane_model != "physical" or self.membrane_elements != "triangles":
            raise ValueError("knit_zones: needs membrane_model 'physical' with membrane_element 'triangles' (the "
                             "linear model has no knit; the bars' strips are not graded)")
        spans = sorted((z.start, z.end, k) for k, z in enumerate(zones))
        for (a0, a1, i), (b0, _, j) in zip(spans, spans[1:], strict=False):
            if b0 < a1:
                raise ValueError(f"knit_zones: zones {i} [{a0:g}, {a1:g}) and {j} (from {b0:g}) overlap")
        m = self.machine
        need = 1 + m.waste_carriers + m.pockets_per_course + len(zones)
        if need > m.carriers:
            raise ValueError(f"knit_zones: {len(zones)} zones need a carrier each, {need} carriers in all with the "
                             f"body's, the waste yarn's and the pockets' (machine.carriers is {m.carriers})")

    def _checked_grades(self) -> float:
        """The largest gradation factor on the strut lengths over the petal's units; ValueError naming the field
        whose coefficients or factors are out of their limits."""
        for name, terms, count in (("length_grade_rows", self.length_grade_rows, self.rows),
                                   ("length_grade_columns", self.length_grade_columns, self.columns)):
            if not all(math.isfinite(c) and abs(c) <= 1.0 for c in terms):
                raise ValueError(f"{name}: coefficients must be finite and in [-1, 1], got {list(terms)}")
            low = min(_grade(terms, k, count) for k in range(count))
            high = max(_grade(terms, k, count) for k in range(count))
            if low < MIN_GRADE or high > MAX_GRADE:
                raise ValueError(f"{name}: the factor on the strut lengths ranges {low:.3g} to {high:.3g} over the "
                                 f"petal's {count} {'rows' if name.endswith('rows') else 'columns'}; it must stay in "
                                 f"[{MIN_GRADE}, {MAX_GRADE}]")
        return max(self.length_factor(a, b) for a in range(self.rows) for b in range(self.columns))

    @model_validator(mode="after")
    def _consistent(self) -> Design:
        if not isinstance(self.insertion_order, str) and len(self.insertion_order) != self.rows * self.columns:
            raise ValueError(f"insertion_order: needs one order per unit of a petal (rows x columns = "
                             f"{self.rows * self.columns}), got {len(self.insertion_order)}")
        for k, length in enumerate(self.wale_strut_lengths):
            if not (0.005 < length <= 10.0 and math.isfinite(length)):
                raise ValueError(f"wale_strut_lengths[{k}] must be in (0.005, 10] m, got {length}")
        self._checked_zones()
        top = self._checked_grades()
        drawn_wale = top * max(self.wale_strut_lengths) / self.wale_stretch
        if drawn_wale >= self.petal_length:
            raise ValueError(
                f"wale_strut_lengths: the longest drawn wale strut ({drawn_wale:.3g} m = length / "
                f"wale_stretch) must be shorter than petal_length ({self.petal_length:.3g} m)")
        drawn_course = top * self.course_strut_length / self.course_stretch
        if drawn_course >= max(self.petal_base_width, self.petal_tip_width):
            raise ValueError(
                f"course_strut_length: the drawn course strut ({drawn_course:.3g} m) must be narrower "
                f"than the petal ({max(self.petal_base_width, self.petal_tip_width):.3g} m)")
        need = (self.rows - 1) * self.row_spacing + drawn_wale
        if need > self.petal_length + 1e-9:
            raise ValueError(
                f"rows: {self.rows} rows at row_spacing {self.row_spacing:.3g} m with drawn wale struts "
                f"of {drawn_wale:.3g} m need {need:.3g} m, more than petal_length {self.petal_length:.3g} m")
        sector = 2 * math.pi / self.n_petals
        if self.hub_radius > 0 and self.petal_base_width > 2 * self.hub_radius * math.sin(sector / 2) + 1e-9:
            raise ValueError(
                f"petal_base_width: {self.petal_base_width:.3g} m overlaps the neighbouring petals at "
                f"hub_radius {self.hub_radius:.3g} m (at most {2 * self.hub_radius * math.sin(sector / 2):.3g} m)")
        if self.membrane_resolution is not None:
            if self.membrane_model != "physical":
                raise ValueError("membrane_resolution: needs membrane_model 'physical' (the 'linear' model's "
                                 "cable_ea is per cable: a finer net would be a stiffer membrane)")
            nodes = self.membrane_nodes_estimate
            if nodes > MAX_MEMBRANE_NODES:
                raise ValueError(
                    f"membrane_resolution: {self.membrane_resolution:.3g} m meshes about {nodes:,} nodes, more "
                    f"than {MAX_MEMBRANE_NODES:,}: at least "
                    f"{self.membrane_resolution * math.sqrt(nodes / MAX_MEMBRANE_NODES):.3g} m")
        bad = outline_violations(self)  # the layout itself decides
        if bad:
            raise ValueError(
                "column_spacing, stagger, cross_angle or the petal widths: " + "; ".join(bad)
                + f" (petal_base_width {self.petal_base_width:.3g} m, petal_tip_width "
                f"{self.petal_tip_width:.3g} m)")
        return self
