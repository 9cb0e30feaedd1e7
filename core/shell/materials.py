"""Materials as data, in SI units, each value with its source or marked as assumed.

- :class:`StrutSection`: the paper's 14 mm carbon-fibre tube (Sec. 4.3), cut in two and joined by
  a sleeve: EA, EI, mass per length, the pin-ended Euler load of a strut of a given length
  (with the sleeve's knock-down on EI) and its crushing load.
- :class:`KnitCurve`: tension per metre width (N/m) against engineering strain, a monotone,
  tension-only table; :class:`KnitMaterial` holds one per direction (wale, course), the strength
  per direction and the areal mass. The default is piquet lacoste in 550D spandex-polyester
  (Sec. 3.1) with an *assumed* J-curve (no test data for it is published; replace it with
  measured curves, e.g. those of Monticelli and Zanelli, IABSE Prague 2022).
- The pocket yarn (540D UHMWPE-spandex, single jersey) as its own :class:`KnitMaterial`.
- :class:`Footing`: how a foot stands: a pin, a socket (a tube end in a printed cone) or a clamp, on a
  base of a given mass that may lift, slide or tip.
- :class:`SafetyFactors`: partial factors, named, with their sources.
- :class:`Loads`: the load cases' magnitudes (wind pressure and pattern, a visitor's push, an
  apex load), with their sources.

Everything here is a pydantic model, so a user supplies a measured curve as JSON
(``{"knit": {"wale": {"strain": [...], "tension": [...]}}}`` in a design).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = ["Footing", "KnitCurve", "KnitMaterial", "KnitZone", "Loads", "SafetyFactors", "StrutSection", "j_curve"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StrutSection(_Strict):
    """A circular hollow strut section (default: the paper's 14 mm carbon tube, Sec. 4.3)."""

    outer_diameter: float = Field(default=0.014, gt=0.0, le=0.5, description="m (paper Sec. 4.3: 14 mm)")
    wall: float = Field(default=0.001, gt=0.0, le=0.1, description="wall thickness, m (assumed: 1 mm)")
    youngs_modulus: float = Field(
        default=115e9, gt=0.0, le=1e12,
        description="axial E, Pa (assumed: pultruded or roll-wrapped carbon tubes are 100-130 GPa)")
    density: float = Field(default=1550.0, gt=0.0, le=20_000.0, description="kg/m^3 (carbon-epoxy, assumed)")
    compressive_strength: float = Field(
        default=600e6, gt=0.0, le=10e9, description="Pa (assumed: 0.5-1 GPa for carbon tubes)")
    sleeve_knockdown: float = Field(
        default=0.8, gt=0.0, le=1.0,
        description="factor on EI for the mid-length sleeve joint of a two-piece strut (assumed until tested)")
    sleeve_mass: float = Field(default=0.01, ge=0.0, le=10.0, description="kg per strut (assumed: an aluminium sleeve)")
    end_cap_mass: float = Field(default=0.002, ge=0.0, le=10.0,
                                description="kg per strut end (assumed: a 2 g plastic cap that keeps the tube's "
                                            "end from cutting its pocket)")

    @model_validator(mode="after")
    def _hollow(self) -> StrutSection:
        if 2 * self.wall >= self.outer_diameter:
            raise ValueError(f"wall: {self.wall} m is at least half the outer_diameter {self.outer_diameter} m")
        return self

    @property
    def area(self) -> float:
        """Cross-section area, m^2."""
        d, t = self.outer_diameter, self.wall
        return math.pi / 4 * (d**2 - (d - 2 * t) ** 2)

    @property
    def second_moment(self) -> float:
        """Second moment of area, m^4."""
        d, t = self.outer_diameter, self.wall
        return math.pi / 64 * (d**4 - (d - 2 * t) ** 4)

    @property
    def ea(self) -> float:
        """Axial stiffness, N."""
        return self.youngs_modulus * self.area

    @property
    def ei(self) -> float:
        """Bending stiffness of the tube, N m^2 (without the sleeve's knock-down)."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass_per_length(self) -> float:
        """kg/m of tube."""
        return self.density * self.area

    def euler_load(self, length: np.ndarray | float) -> np.ndarray:
        """Pin-ended buckling load ``pi^2 k EI / L^2`` (N) with the sleeve's knock-down k."""
        return np.asarray(math.pi**2 * self.sleeve_knockdown * self.ei / np.asarray(length, float) ** 2)

    @property
    def elastic_moment(self) -> float:
        """Bending moment at which the extreme fibre reaches the compressive strength, N m
        (``f W``, W = 2 I / D the elastic section modulus)."""
        return self.compressive_strength * 2.0 * self.second_moment / self.outer_diameter

    @property
    def crushing_load(self) -> float:
        """Axial compressive strength times area, N."""
        return self.compressive_strength * self.area


class Footing(_Strict):
    """How each foot stands (default: a pin on the ground, anchored; the pavilion's: sockets in weighted bases).

    - ``pin``: the strut end is held in place and free to turn (the form-finding's support).
    - ``socket``: the tube end sits in a printed cone of depth d. The tube bears on the cone's wall over d,
      a Winkler bed of modulus ``k_w = E_s D / t`` (the wall of thickness t compressed across the tube's
      diameter D), so the socket turns as a rigid pile in that bed: ``k_socket = k_w d^3 / 12`` (N m per
      radian, the rotation about mid-depth under a moment). In series with the strut's own bending: the
      strut's far end is pinned in its pocket, so its chord turns under a moment M at the foot by
      ``M / k_socket + M L / (3 EI)`` (a cantilever with a tip load: ``P L^3 / (3 EI)`` over L, with M = P L).
      The foot's rotational stiffness on the strut's chord is therefore ``1 / (1 / k_socket + L / (3 EI))``.
    - ``clamp``: a socket that does not give: ``3 EI / L``.

    The moment capacity of the seat is the smaller of the tube's elastic moment (``f W``) and the cone's
    bearing, ``p_b D d^2 / 4`` (the plastic couple of a pile over its depth).

    The base is a body of ``base_mass`` standing on the floor (None: anchored to it, not checked). It lifts
    when the foot pulls it up by more than its weight, slides when the foot's horizontal force exceeds
    ``friction`` times what presses it down, and tips when the foot's moment (the socket's, plus the
    horizontal force times ``seat_height``) exceeds what presses it down times ``base_radius``. Every value
    below is an assumption (the paper publishes only "3D-printed conical bases ... further weighted down",
    Sec. 4.2), each a parameter.
    """

    kind: Literal["pin", "socket", "clamp"] = Field(
        default="pin", description="'pin': free to turn; 'socket': a tube end in a printed cone (its depth, wall "
                                   "and material below); 'clamp': held against turning (3 EI / L on the chord)")
    socket_depth: float = Field(default=0.05, gt=0.0, le=1.0, description="depth of the cone the tube sits in, m "
                                                                          "(assumed: 50 mm, 3.5 tube diameters)")
    socket_wall: float = Field(default=0.003, gt=0.0, le=0.1,
                               description="printed wall between the tube and the cone's outside, m (assumed)")
    socket_modulus: float = Field(default=3.5e9, gt=0.0, le=1e12,
                                  description="E of the printed cone, Pa (assumed: PLA, 3-3.6 GPa)")
    socket_bearing_strength: float = Field(
        default=40e6, gt=0.0, le=10e9, description="bearing strength of the printed cone, Pa (assumed: PLA, 40-60 MPa)")
    base_mass: float | None = Field(
        default=None, gt=0.0, le=10_000.0,
        description="kg of each base with its weights; unset: anchored to the floor (lift, slide and tip not checked)")
    friction: float = Field(default=0.4, gt=0.0, le=2.0,
                            description="static friction coefficient of a base on the floor (assumed: plastic on "
                                        "a wooden or concrete floor, 0.3-0.5)")
    base_radius: float = Field(default=0.15, gt=0.0, le=5.0,
                               description="distance from the foot to the base's edge it would tip over, m (assumed)")
    seat_height: float = Field(default=0.05, ge=0.0, le=5.0,
                               description="height of the foot above the floor, m: the lever of its horizontal force "
                                           "about the base's edge (assumed: the cone's depth)")

    def socket_stiffness(self, section: StrutSection) -> float:
        """``k_w d^3 / 12`` (N m per radian) of the cone alone (see the class); inf for a clamp, 0 for a pin."""
        if self.kind == "pin":
            return 0.0
        if self.kind == "clamp":
            return math.inf
        bed = self.socket_modulus * section.outer_diameter / self.socket_wall
        return bed * self.socket_depth**3 / 12.0

    def rotational_stiffness(self, section: StrutSection, length: np.ndarray | float) -> np.ndarray:
        """The foot's stiffness against its strut's chord turning, N m per radian (see the class): the seat in
        series with the strut's bending (EI with the sleeve's knock-down), 0 for a pin."""
        length = np.asarray(length, dtype=float)
        seat = self.socket_stiffness(section)
        if seat == 0.0:
            return np.zeros_like(length)
        strut = 3.0 * section.sleeve_knockdown * section.ei / length
        return np.asarray(strut if math.isinf(seat) else 1.0 / (1.0 / seat + 1.0 / strut))

    def moment_capacity(self, section: StrutSection) -> float:
        """The seat's moment capacity before the material factor, N m: the tube's elastic moment or the
        cone's bearing ``p_b D d^2 / 4``, the smaller (a clamp: the tube's; a pin: 0)."""
        if self.kind == "pin":
            return 0.0
        bearing = self.socket_bearing_strength * section.outer_diameter * self.socket_depth**2 / 4.0
        return section.elastic_moment if self.kind == "clamp" else min(section.elastic_moment, bearing)

    def base_checks(self, reaction: np.ndarray, moment: np.ndarray, gravity: float) -> dict[str, np.ndarray]:
        """Each base's utilizations (lift, slide, tip) under the foot reactions ``reaction`` ((F, 3) N, the
        force the base gives the structure, z up) and the socket moments ``moment`` ((F,) N m). 1 is the
        threshold; a lifted base slides and tips at any force (its utilizations are then capped at 1e3).
        Empty arrays for an anchored base."""
        reaction = np.asarray(reaction, dtype=float).reshape(-1, 3)
        if self.base_mass is None:
            empty = np.zeros(0)
            return {"lift": empty, "slide": empty, "tip": empty}
        weight = self.base_mass * gravity
        pressed = weight + reaction[:, 2]  # the floor's normal force on the base
        horizontal = np.hypot(reaction[:, 0], reaction[:, 1])
        lift = np.maximum(-reaction[:, 2], 0.0) / weight
        held = np.maximum(pressed, 1e-3 * weight)
        slide = np.minimum(horizontal / (self.friction * held), 1e3)
        tip = np.minimum((np.abs(moment) + horizontal * self.seat_height) / (held * self.base_radius), 1e3)
        return {"lift": lift, "slide": slide, "tip": tip}


def j_curve(secant_at_100: float, linear_share: float = 0.3, max_strain: float = 3.0, points: int = 25
            ) -> KnitCurve:
    """The assumed stiffening knit law ``T = T100 (a eps + (1 - a) eps^3)`` tabulated on [0, max_strain].

    ``T100`` is the secant tension per width at 100 % strain (N/m), ``a`` the linear share: the
    tangent at 100 % is ``(3 - 2a)`` times the secant (2.4 for a = 0.3), the stiffening the paper
    describes for a knit whose loops first rearrange and whose yarns then straighten.
    """
    eps = np.linspace(0.0, max_strain, points)
    t = secant_at_100 * (linear_share * eps + (1.0 - linear_share) * eps**3)
    return KnitCurve(strain=tuple(float(v) for v in eps), tension=tuple(float(v) for v in t))


class KnitCurve(_Strict):
    """Tension per metre width (N/m) against engineering strain, tension-only, monotone; extended
    past its last point with its last slope.

    ``test`` says how it was measured. The cable net (bars of cotangent width) reproduces an
    *equibiaxial* stretch exactly and otherwise behaves as an isotropic membrane of Poisson's ratio
    1/3 (the bar-net equivalence; checked against the Foppl-Hencky membrane in the tests), so a
    uniaxial test curve (free to contract sideways) is raised by 1 / (1 - 1/3) = 1.5 for the net.
    """

    strain: tuple[float, ...] = Field(min_length=2, max_length=64, description="engineering strains, from 0")
    tension: tuple[float, ...] = Field(min_length=2, max_length=64, description="N per m width at each strain")
    test: Literal["equibiaxial", "uniaxial"] = Field(
        default="equibiaxial", description="equibiaxial (used as given) or uniaxial (x 1.5 in the net)")

    @property
    def net_tension(self) -> tuple[float, ...]:
        """The tension per width the cable net's bars carry at each strain (see the class)."""
        factor = 1.5 if self.test == "uniaxial" else 1.0
        return tuple(factor * t for t in self.tension)

    @model_validator(mode="after")
    def _monotone(self) -> KnitCurve:
        s, t = self.strain, self.tension
        if len(s) != len(t):
            raise ValueError(f"strain and tension need the same number of points ({len(s)} != {len(t)})")
        if not all(math.isfinite(v) for v in (*s, *t)):
            raise ValueError("strain and tension must be finite")
        if s[0] != 0.0 or t[0] != 0.0:
            raise ValueError(f"the first point must be (0, 0): an unstretched knit carries nothing, "
                             f"got ({s[0]}, {t[0]})")
        for k in range(1, len(s)):
            if s[k] <= s[k - 1]:
                raise ValueError(f"strain[{k}]: strains must increase ({s[k]} after {s[k - 1]})")
            if t[k] < t[k - 1]:
                raise ValueError(f"tension[{k}]: tensions must not decrease ({t[k]} after {t[k - 1]})")
        if t[-1] <= 0.0:
            raise ValueError("tension: the curve carries no tension")
        if s[-1] > 20.0:
            raise ValueError(f"strain[{len(s) - 1}]: {s[-1]} is beyond any yarn (at most 20)")
        return self

    def at(self, strain: float | np.ndarray) -> np.ndarray:
        """Tension per width (N/m) at ``strain`` (0 below zero strain: tension-only)."""
        s, t = np.asarray(self.strain), np.asarray(self.tension)
        e = np.asarray(strain, float)
        slope = (t[-1] - t[-2]) / (s[-1] - s[-2])
        out = np.where(e > s[-1], t[-1] + slope * (e - s[-1]), np.interp(e, s, t))
        return np.where(e > 0.0, out, 0.0)

    def tangent(self, strain: float) -> float:
        """dT/d(strain) (N/m) at ``strain`` (the right-hand slope at a table point)."""
        s, t = np.asarray(self.strain), np.asarray(self.tension)
        k = int(np.clip(np.searchsorted(s, strain, side="right") - 1, 0, len(s) - 2))
        return float((t[k + 1] - t[k]) / (s[k + 1] - s[k]))


# Piquet lacoste, 550D spandex-polyester (paper Sec. 3.1). Assumed: a secant of 200 N/m wale-wise
# and 100 N/m course-wise at 100 % strain, inside the physics notes' "tens to a few hundred N/m"
# and 2x stiffer wale-wise (Sec. 2.1); tabulated to 300 %, the yarn's elongation.
_BODY_WALE = j_curve(200.0)
_BODY_COURSE = j_curve(100.0)
# Pocket: 540D UHMWPE-spandex single jersey (Sec. 3.1): assumed 5x stiffer than the body.
_POCKET = j_curve(1000.0)


class KnitMaterial(_Strict):
    """A knit: one curve per direction, strength per direction, areal mass."""

    name: str = Field(default="piquet lacoste, 550D spandex-polyester (paper Sec. 3.1)", max_length=200)
    wale: KnitCurve = Field(default=_BODY_WALE, description="wale-wise tension per width against strain")
    course: KnitCurve = Field(default=_BODY_COURSE, description="course-wise tension per width against strain")
    strength_wale: float = Field(
        default=3960.0, gt=0.0, le=1e6,
        description="wale-wise breaking tension per width, N/m: the wale curve's tension at the yarn's "
                    "elongation at break (the default curve's at 300 %; 33 kN/m is an upper bound from 18 N a "
                    "yarn, physics notes). At most that tension: the knit cannot carry more than it holds "
                    "when its yarn breaks")
    strength_course: float = Field(default=1980.0, gt=0.0, le=1e6,
                                   description="course-wise, N/m: the course curve's tension at break (as above)")
    elongation_at_break: float = Field(
        default=3.0, gt=0.0, le=20.0,
        description="strain at which the yarn breaks (550D spandex-polyester: about 300 %, assumed from the "
                    "spandex share); the strengths may not exceed the curves' tensions there")
    shear_rigidity: float = Field(
        default=10.0, ge=0.0, le=1e5,
        description="in-plane shear rigidity G of the knit at small strain under a light pretension, N/m "
                    "(shear force per width per radian; assumed: Kawabata KES-FB1 gives knits about "
                    "0.2-0.6 gf/cm/degree, 11-34 N/m). The triangle membrane carries it by two tension-only "
                    "diagonal fibre families of 2 G each (core.engine.elements.membranes)")
    areal_mass: float = Field(
        default=0.19, ge=0.0, le=100.0,
        description="kg/m^2 on the net's triangles, for the 'linear' model and the physical bar net (as in "
                    "0.12.0); the triangle membrane weighs the knit plan's yarn instead (its stitches, loop length "
                    "and deniers: 0.33 kg/m^2 of relaxed body for the pavilion, core.shell.model.dead_load)")
    thickness: float = Field(default=0.0015, gt=0.0, le=0.05, description="m (assumed: 1.5 mm)")
    plies: float = Field(
        default=1.0, ge=1.0, le=8.0,
        description="ends of this knit's yarn knitted as one (a doubled yarn in the same stitch): the curves, the "
                    "strengths, the shear rigidity and the yarn's mass (the knit plan's, the dead load's and the "
                    "areal mass) times this, the stitches and the shrinkage as they are (assumed: the loops of a "
                    "plied yarn share the load alike; not checked against the 15-gauge needle's yarn range). "
                    "1: the knit as given")

    @model_validator(mode="after")
    def _breaks_within_its_yarn(self) -> KnitMaterial:
        for name, curve, strength in (("wale", self.wale, self.strength_wale),
                                      ("course", self.course, self.strength_course)):
            at_break = float(curve.at(self.elongation_at_break))
            if strength > at_break * (1 + 1e-9):
                raise ValueError(
                    f"strength_{name}: {strength:g} N/m is more than the {name} curve carries at the yarn's "
                    f"elongation_at_break {self.elongation_at_break:g} ({at_break:.4g} N/m): the knit would "
                    f"stretch past breaking before reaching its strength")
        return self

    def plied(self) -> KnitMaterial:
        """This knit with :attr:`plies` taken into its curves, strengths, shear and areal mass (``plies`` 1 then):
        what the models and the strength checks use."""
        p = self.plies
        if p == 1.0:
            return self

        def times(curve: KnitCurve) -> KnitCurve:
            return curve.model_copy(update={"tension": tuple(p * t for t in curve.tension)})

        return self.model_copy(update={
            "wale": times(self.wale), "course": times(self.course), "strength_wale": p * self.strength_wale,
            "strength_course": p * self.strength_course, "shear_rigidity": p * self.shear_rigidity,
            "areal_mass": p * self.areal_mass, "plies": 1.0})

    def fibre_tables(self) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
        """The triangle membrane's fibre laws (strain, N/m): wale, course and the diagonals' shear law.

        An equibiaxial stretch stretches every fibre family alike, so the diagonals (2 G each) add 2 G eps
        to both directions' tension: their share is taken off the equibiaxial curves, which the membrane
        then reproduces exactly at every strain (tests/unit/shell/test_membrane_model.py). A uniaxial
        curve is used as given: in a uniaxial test the diagonals shorten with the lateral contraction
        and carry nearly nothing."""
        g2 = 2.0 * self.shear_rigidity
        out = []
        for curve in (self.wale, self.course):
            s = np.asarray(curve.strain)
            t = np.asarray(curve.tension) - (g2 * s if curve.test == "equibiaxial" else 0.0)
            out.append((tuple(float(v) for v in s), tuple(float(v) for v in t)))
        out.append(((0.0, 1.0), (0.0, g2 if g2 > 0 else 1e-12)))
        return out

    @model_validator(mode="after")
    def _diagonals_within_the_curves(self) -> KnitMaterial:
        g2 = 2.0 * self.shear_rigidity
        for name, curve in (("wale", self.wale), ("course", self.course)):
            if curve.test != "equibiaxial":
                continue
            slopes = np.diff(curve.tension) / np.diff(curve.strain)
            if slopes.min() < g2 * (1 - 1e-9):
                raise ValueError(
                    f"shear_rigidity: {self.shear_rigidity:g} N/m needs every slope of the equibiaxial {name} "
                    f"curve to be at least 2 G = {g2:g} N/m (its smallest is {slopes.min():.4g}): the diagonals "
                    f"would carry more than the curve")
        return self


class KnitZone(_Strict):
    """A band of the petal knitted in another yarn or stitch (the paper's next step, Sec. 5: knit "with more
    extreme and complex variations of stiffness and elasticity").

    The petal is knitted in courses across it, course 0 at the centre, so a band between two distances from the
    hub edge is a run of whole courses: the knitting machine changes yarn between courses (stripes), one carrier
    a zone, and no course mixes two body yarns. The zone's triangles (by their flat centroid) take its knit's
    curves and strengths, its yarn's mass follows its denier and plies; the stitch dimensions stay the body's
    (``MachineProfile.course_height``, ``wale_width``: assumed, a yarn of about the same count on the same
    gauge). The hub's triangles are always the body knit."""

    start: float = Field(ge=0.0, lt=1.0, description="where the zone begins: its share of petal_length from the "
                                                     "hub edge (0) toward the tip (1)")
    end: float = Field(gt=0.0, le=1.0, description="where it ends, as start (the band is [start, end))")
    knit: KnitMaterial = Field(description="the zone's knit: its curves, strengths, shear rigidity and plies")
    denier: float | None = Field(default=None, gt=0.0, le=10_000.0,
                                 description="the zone yarn's grams per 9000 m; unset: the body yarn's")
    stitch: Literal["piquet_lacoste", "single_jersey"] = Field(
        default="piquet_lacoste", description="the zone's stitch in the knitout program: the body's piquet lacoste "
                                              "(tucks every other course) or plain single jersey (knit only)")
    yarn: str = Field(default="zone yarn", min_length=1, max_length=80,
                      description="the zone yarn's name, for the carriers and the knit plan")

    @model_validator(mode="after")
    def _ordered(self) -> KnitZone:
        if self.end <= self.start:
            raise ValueError(f"end: {self.end:g} must be after start {self.start:g}")
        return self


POCKET_YARN = KnitMaterial(name="pocket: 540D UHMWPE-spandex single jersey (paper Sec. 3.1)", wale=_POCKET,
                           course=_POCKET, strength_wale=19800.0, strength_course=19800.0, areal_mass=0.3)


class SafetyFactors(_Strict):
    """Partial factors for the ultimate limit state checks (each a parameter)."""

    permanent: float = Field(default=1.35, ge=1.0, le=3.0,
                             description="on self-weight when unfavourable (EN 1990 Table A1.2(B))")
    variable: float = Field(default=1.5, ge=1.0, le=3.0,
                            description="on wind and visitor loads (EN 1990 Table A1.2(B))")
    strut: float = Field(default=1.3, ge=1.0, le=5.0,
                         description="material factor on strut buckling and crushing (assumed; FRP codes "
                                     "such as CEN/TS 19101 use 1.2-1.5)")
    membrane: float = Field(default=3.0, ge=1.0, le=10.0,
                            description="on the knit's breaking tension (assumed; fabric membranes use "
                                        "combined strength reduction factors of about 3-6, JRC 2016 "
                                        "'Prospect for European guidance for tensile membrane structures')")
    pocket: float = Field(default=2.0, ge=1.0, le=10.0, description="on the pocket yarn's strength (assumed)")


class Loads(_Strict):
    """The load cases applied after form-finding (magnitudes before the partial factors)."""

    wind_pressure: float = Field(
        default=300.0, ge=0.0, le=5000.0,
        description="peak velocity pressure q_p, Pa (assumed: about a 22 m/s gust, q = rho v^2 / 2; "
                    "EN 13782 lets a temporary structure that is closed or taken down above a stated "
                    "wind speed be designed for that speed)")
    wind_direction: float = Field(default=0.0, ge=-360.0, le=360.0, description="degrees from +x, the wind's heading")
    cp_windward: float = Field(
        default=0.8, ge=0.0, le=2.0,
        description="pressure coefficient on faces turned to the wind (EN 1991-1-4 Fig. 7.12, domes: "
                    "up to about +0.8 at the windward base)")
    cp_crown: float = Field(
        default=1.0, ge=0.0, le=3.0,
        description="suction coefficient on faces turned up (EN 1991-1-4 Fig. 7.12: about -1.2 to -0.8 "
                    "over a dome's crown)")
    permeability: float = Field(
        default=1.0, gt=0.0, le=1.0, description="share of the pressure an open knit keeps (1: airtight, conservative)")
    visitor_push: float = Field(
        default=150.0, ge=0.0, le=5000.0,
        description="horizontal push of a visitor on an opening's edge, N (assumed; EN 1991-1-1 Table "
                    "6.12 line loads on barriers are 0.2-1 kN/m)")
    apex_load: float = Field(default=100.0, ge=0.0, le=5000.0,
                             description="downward point load at the apex, N (assumed: a light or a pull)")
