"""From the flat membrane to stitches (paper Sec. 3): stitch maps, sections, pockets,
carriers, seams and estimates. Pure: arrays and numbers in, a ``KnitPlan`` out.

A petal's knit piece is its outline plus the hub triangle its own hub edge closes (centre, hub
corners). The triangles between neighbouring petals at the hub are darts: the neighbouring
petals' hub sides are sewn together (see ``seams``), so the crown closes into a shallow cone.
(The cable net models those triangles as membrane: a stated approximation, like the paper's
single idealised net.)

The piece is drawn in its knitting frame: courses across the petal, wales along it, course 0 at
the centre, and scaled so one pixel is one body stitch (paper Sec. 3.2): a course is
``course_height`` of relaxed fabric, a wale ``wale_width``. Each strut end is a pocket: a tubular
single-jersey region in the pocket yarn sized by that yarn's stitch dimensions (so the relaxed
pocket holds the strut end), inside a single-jersey reinforcement of the same yarn; the rest of
the piece is the piquet-lacoste body. Outside the outline the section is either empty (shaping)
or waste yarn (``MachineProfile.outside``).

A piece longer than the data input limit is cut across into bands of equal courses, one wider
than the usable needles into strips; each cut gets ``seam_allowance`` on both sides. Each pocket
needs a pocket-yarn carrier for the courses it spans; the carriers are assigned by interval
colouring (optimal for intervals) and a course needing more than the profile has is an error
naming the section, the course and the pockets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.knit.carriers import BODY_CARRIER, WASTE_LEFT, WASTE_RIGHT, pocket_carriers, zone_carrier
from core.shell.design import Design, MachineProfile
from core.shell.pattern import COURSE, StrutPattern, petal_piece, to_local
from core.types import FloatArray, IntArray

__all__ = [
    "BODY", "EMPTY", "KNITS", "LEGEND", "PALETTE", "POCKET", "REINFORCEMENT", "WASTE", "ZONE",
    "KnitPlan", "KnitPlanError", "Pocket", "Seam", "Section", "ZoneYarn", "knit_plan", "section_names",
]

EMPTY, BODY, REINFORCEMENT, POCKET, WASTE = 0, 1, 2, 3, 4
LEGEND = {
    EMPTY: "no stitch (outside the outline, shaped away)",
    BODY: "body: piquet lacoste, spandex-polyester",
    REINFORCEMENT: "pocket reinforcement: single jersey, UHMWPE-spandex",
    POCKET: "pocket: tubular single jersey (front and back), UHMWPE-spandex",
    WASTE: "waste: single jersey, water-soluble yarn (dissolved)",
}
ZONE = 8
"""The stitch code of knit zone k is ZONE + k (``Design.knit_zones``; 5 is the stitch map's text colour)."""
ZONE_COLOURS = ((70, 170, 110), (150, 100, 190), (40, 170, 180), (200, 120, 160))
PALETTE = {EMPTY: (255, 255, 255), BODY: (90, 140, 200), REINFORCEMENT: (250, 190, 60),
           POCKET: (200, 40, 40), WASTE: (190, 190, 190),
           **{ZONE + k: rgb for k, rgb in enumerate(ZONE_COLOURS)}}
KNITS = (BODY, *range(ZONE, ZONE + len(ZONE_COLOURS)))
"""The codes of the membrane's knits: the body and its zones."""
FABRIC = (*KNITS, REINFORCEMENT, POCKET)



class KnitPlanError(ValueError):
    """The shell cannot be knitted on the profile (names the section, the course, the pockets)."""


@dataclass(frozen=True)
class Pocket:
    end: int
    """Strut-end index (the pattern's ``ends`` row)."""
    strut: int
    kind: str
    petal: int
    centre: tuple[int, int]
    """(course, needle) of the strut end in the petal's stitch grid."""
    courses: tuple[int, int]
    """Tube course range in the petal grid, inclusive."""
    needles: tuple[int, int]
    """Tube needle range (over all its courses) in the petal grid, inclusive."""
    section: str = ""
    carrier: int = 0


@dataclass(frozen=True)
class ZoneYarn:
    """A knit zone as the machine knits it (``Design.knit_zones[index]``)."""

    index: int
    code: int
    """Its stitch code in the maps (:data:`ZONE` + index)."""
    carrier: int
    yarn: str
    denier: float
    plies: float
    stitch: str
    """'piquet_lacoste' or 'single_jersey'."""
    courses: tuple[float, float]
    """The band, m along the petal from its hub edge: [start, end)."""

    @property
    def key(self) -> str:
        """Its name among the yarns: ``zone-1``, ``zone-2``..."""
        return f"zone-{self.index + 1}"

    @property
    def label(self) -> str:
        stitch = self.stitch.replace("_", " ")
        return f"zone {self.index + 1}: {stitch}, {self.yarn} ({self.denier:g}D x {self.plies:g})"


@dataclass(frozen=True)
class Seam:
    a: str
    a_edge: str
    b: str
    b_edge: str
    length: float
    kind: str
    """``cut`` (a section cut, overlap ``seam_allowance``) or ``dart`` (between petals at the hub)."""


@dataclass(frozen=True, eq=False)
class Section:
    name: str
    petal: int
    band: int
    strip: int
    courses: tuple[int, int]
    """Course range in the petal grid, half-open."""
    needles: tuple[int, int]
    """Needle range in the petal grid, half-open."""
    map: np.ndarray
    """(courses, needles) uint8 stitch codes, row 0 knitted first."""
    tube: np.ndarray = field(repr=False)
    """(courses, needles) int32: index into ``pockets`` of the tube at that stitch, else -1."""
    region: np.ndarray = field(repr=False)
    """(courses, needles) int32: index into ``pockets`` of the reinforcement or tube, else -1."""
    pockets: list[Pocket]
    carriers: dict[int, str]
    """Carrier number -> its yarn, for this section."""
    patch_carriers: dict[int, int]
    """Pocket patch id (the values of ``region``) -> its carrier."""
    zones: tuple[ZoneYarn, ...] = ()
    """The knit zones whose stitches this section holds."""
    plies: dict[str, float] = field(default_factory=dict)
    """Ends of the body's and the pocket's yarn knitted as one (``KnitMaterial.plies``; 1 when not given)."""

    @property
    def legend(self) -> dict[int, str]:
        """Stitch code -> its meaning: :data:`LEGEND` and this section's zones."""
        return {**LEGEND, **{z.code: z.label for z in self.zones}}

    @property
    def width(self) -> int:
        return int(self.map.shape[1])

    @property
    def height(self) -> int:
        return int(self.map.shape[0])

    def counts(self) -> dict[str, int]:
        codes = np.bincount(self.map.ravel(), minlength=ZONE + len(ZONE_COLOURS))
        return {"body": int(codes[BODY]), "reinforcement": int(codes[REINFORCEMENT]),
                "pocket": int(codes[POCKET]), "waste": int(codes[WASTE]),
                **{z.key: int(codes[z.code]) for z in self.zones}}


@dataclass(frozen=True, eq=False)
class KnitPlan:
    machine: MachineProfile
    sections: list[Section]
    pockets: list[Pocket]
    seams: list[Seam]
    petal_grids: list[tuple[float, float]]
    """Per petal: (s0, t0), the local coordinates of stitch (0, 0)'s corner, m."""
    notes: list[str]
    body_plies: float = 1.0
    """Ends of the body yarn knitted as one (``KnitMaterial.plies``): its metres and grams times this."""
    pocket_plies: float = 1.0
    """The same for the pocket yarn (``design.pocket_yarn.plies``)."""
    zones: tuple[ZoneYarn, ...] = ()
    """The knit zones (``Design.knit_zones``), each a yarn on its own carrier."""

    @property
    def yarns(self) -> tuple[str, ...]:
        """The yarns the estimates count: body, pocket, waste, then each zone's."""
        return ("body", "pocket", "waste", *(z.key for z in self.zones))

    def estimates(self, passes: dict[str, int] | None = None) -> dict[str, Any]:
        """Stitches, courses, carriage passes, machine time and yarn by section and in all.

        Passes come from the generated knitout when given (``core.knit.knitout``), else from the
        model: 1 body pass a course, plus per pocket course its front and back passes, plus one
        pass a course per waste carrier.
        """
        m = self.machine
        out: dict[str, Any] = {"sections": {}, "total": {}}
        tot: dict[str, float] = {}
        for sec in self.sections:
            counts = sec.counts()
            source = "knitout" if passes is not None and sec.name in passes else "model"
            if passes is not None and source == "knitout":
                n_pass = passes[sec.name]
            else:
                pocket_rows = int((sec.region >= 0).any(axis=1).sum())
                tube_rows = int((sec.tube >= 0).any(axis=1).sum())
                waste = m.waste_carriers * sec.height
                n_pass = int(sec.height + pocket_rows + tube_rows + waste)
            width_m = sec.width * m.needle_pitch + 0.1  # carriage overshoot both ends
            seconds = m.time_calibration * n_pass * (width_m / m.carriage_speed + m.turnaround)
            body_m = counts["body"] * m.loop_length * self.body_plies
            pocket_m = (counts["reinforcement"] + 2 * counts["pocket"]) * m.loop_length * self.pocket_plies
            waste_m = counts["waste"] * m.loop_length
            zone_m = {z.key: counts.get(z.key, 0) * m.loop_length * z.plies for z in self.zones}
            row: dict[str, Any] = {
                "stitches": counts["body"] + counts["reinforcement"] + 2 * counts["pocket"] + counts["waste"]
                + sum(counts.get(z.key, 0) for z in self.zones),
                "courses": sec.height, "needles": sec.width, "carriage_passes": n_pass,
                "carriage_passes_source": source,
                "machine_time_h": seconds / 3600,
                "yarn_m": {"body": body_m, "pocket": pocket_m, "waste": waste_m, **zone_m},
                "yarn_g": {"body": body_m * m.body_denier / 9000, "pocket": pocket_m * m.pocket_denier / 9000,
                           "waste": waste_m * m.waste_denier / 9000,
                           **{z.key: zone_m[z.key] * z.denier / 9000 for z in self.zones}},
            }
            out["sections"][sec.name] = row
            for key in ("stitches", "courses", "carriage_passes", "machine_time_h"):
                tot[key] = tot.get(key, 0) + row[key]
            for yarn in self.yarns:
                tot[f"yarn_m_{yarn}"] = tot.get(f"yarn_m_{yarn}", 0) + row["yarn_m"][yarn]
                tot[f"yarn_g_{yarn}"] = tot.get(f"yarn_g_{yarn}", 0) + row["yarn_g"][yarn]
        out["total"] = {
            "stitches": int(tot.get("stitches", 0)), "courses": int(tot.get("courses", 0)),
            "carriage_passes": int(tot.get("carriage_passes", 0)),
            "machine_time_h": tot.get("machine_time_h", 0.0),
            "yarn_m": {y: tot.get(f"yarn_m_{y}", 0.0) for y in self.yarns},
            "yarn_g": {y: tot.get(f"yarn_g_{y}", 0.0) for y in self.yarns},
            "carriage_passes_source": _source([r["carriage_passes_source"] for r in out["sections"].values()]),
        }
        out["machine_time_model"] = (
            "passes x ((section width x needle pitch + 0.1 m) / carriage_speed + turnaround) x "
            "time_calibration; the defaults were calibrated once on the paper's ~30 h for the "
            "pavilion's 6 sections (Sec. 4.2), the only published machine time, with the passes of "
            "the generated programs; sections whose program was not generated count passes by a "
            "simpler model (1 body pass a course, 1 or 2 per pocket course, 1 per waste carrier), "
            "which undercounts them by about a fifth")
        return out


def _source(sources: list[str]) -> str:
    return sources[0] if sources and len(set(sources)) == 1 else "mixed"


def _row_intervals(poly: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For each s, the [t_lo, t_hi] a convex polygon (s, t vertices) covers; NaN where it misses."""
    lo = np.full(len(s), np.inf)
    hi = np.full(len(s), -np.inf)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        s_a, s_b = a[0], b[0]
        if abs(s_b - s_a) < 1e-15:
            hit = np.abs(s - s_a) < 1e-15
            lo[hit] = np.minimum(lo[hit], min(a[1], b[1]))
            hi[hit] = np.maximum(hi[hit], max(a[1], b[1]))
            continue
        u = (s - s_a) / (s_b - s_a)
        hit = (u >= 0) & (u <= 1)
        t = a[1] + u * (b[1] - a[1])
        lo[hit] = np.minimum(lo[hit], t[hit])
        hi[hit] = np.maximum(hi[hit], t[hit])
    miss = lo > hi
    lo[miss], hi[miss] = np.nan, np.nan
    return lo, hi


def _rect(centre: FloatArray, direction: FloatArray, along: float, across: float) -> FloatArray:
    """Corners (s, t) of a rectangle ``along`` x ``across`` centred on ``centre``, counter-clockwise."""
    d = direction / np.linalg.norm(direction)
    n = np.array([-d[1], d[0]])
    a, c = 0.5 * along * d, 0.5 * across * n
    return np.array([centre - a - c, centre + a - c, centre + a + c, centre - a + c])


def _spans(grid_shape: tuple[int, int], poly: FloatArray, s0: float, t0: float,
           m: MachineProfile) -> list[tuple[int, int, int]]:
    """(course, first needle, last needle) of the stitches whose centres lie in a convex polygon."""
    c_lo = max(0, int(math.floor((poly[:, 0].min() - s0) / m.course_height)))
    c_hi = min(grid_shape[0] - 1, int(math.ceil((poly[:, 0].max() - s0) / m.course_height)))
    rows = np.arange(c_lo, c_hi + 1)
    lo, hi = _row_intervals(poly, s0 + (rows + 0.5).astype(np.float64) * m.course_height)
    out = []
    for r, a, b in zip(rows, lo, hi, strict=True):
        if not np.isfinite(a):
            continue
        n_lo = max(0, int(math.ceil((a - t0) / m.wale_width - 0.5)))
        n_hi = min(grid_shape[1] - 1, int(math.floor((b - t0) / m.wale_width - 0.5)))
        if n_hi >= n_lo:
            out.append((int(r), n_lo, n_hi))
    return out


def _fill(grid: np.ndarray, spans: list[tuple[int, int, int]], value: int) -> None:
    for r, a, b in spans:
        grid[r, a:b + 1] = value


def _pocket_rects(design: Design, ends: IntArray, local: FloatArray) -> list[tuple[FloatArray, FloatArray]]:
    """Per end: (tube rectangle, reinforcement rectangle) in local (s, t) coordinates."""
    m = design.machine
    # sized in the pocket yarn's stitches, drawn on the body grid (one pixel one body stitch)
    along = m.pocket_length * m.course_height / m.pocket_course_height
    across = m.pocket_width * m.wale_width / m.pocket_wale_width
    out = []
    for k, e in enumerate(ends):
        mate = e + 1 if e % 2 == 0 else e - 1
        other = local[np.flatnonzero(ends == mate)[0]]
        direction = other - local[k]
        tube = _rect(local[k], direction, along, across)
        grow = m.reinforcement_margin
        reinf = _rect(local[k], direction, along + 2 * grow, across + 2 * grow)
        out.append((tube, reinf))
    return out


NOTES = (
    "one pixel is one body stitch (paper Sec. 3.2); pockets are sized in the pocket yarn's stitches",
    "the triangles between neighbouring petals at the hub are darts: the petals' hub sides are sewn",
    "pocket tubes are knitted along the wales: open at their first course, closed at their last",
)


def knit_plan(pattern: StrutPattern, design: Design) -> KnitPlan:
    """Stitch maps, sections, pockets with carriers, seams. Raises ``KnitPlanError``.

    Each petal is drawn (``_draw_petal``: body, reinforcements, pockets, tubes), cut into
    sections that fit the bed and the data limit (``_cut_sections``), and its sections are
    joined by seams (``_cut_seams``); neighbouring petals are joined at the hub by darts."""
    m = design.machine
    sections: list[Section] = []
    all_pockets: list[Pocket] = []
    seams: list[Seam] = []
    grids = []
    piece = petal_piece(design)
    zones = zone_yarns(design)
    for p in range(len(pattern.axes)):
        drawing = _draw_petal(pattern, design, p, piece, first=len(all_pockets))
        grids.append((drawing.s0, drawing.t0))
        cut, names, layout = _cut_sections(drawing, m, zones)
        sections += cut
        seams += _cut_seams(drawing.grid, names, layout, m)
        all_pockets += drawing.pockets
    seams += _hub_darts(design, sections, len(pattern.axes))
    plies = {"body": design.knit.plies, "pocket": design.pocket_yarn.plies}
    sections = [replace(s, plies=plies) for s in sections]
    return KnitPlan(machine=m, sections=sections, pockets=all_pockets, seams=seams, petal_grids=grids,
                    notes=list(NOTES) + ([ZONE_NOTE] if zones else []), body_plies=design.knit.plies,
                    pocket_plies=design.pocket_yarn.plies, zones=zones)


ZONE_NOTE = ("knit zones are bands of whole courses: the machine changes yarn between courses, each zone's yarn on a "
             "carrier of its own; its stitches are the body's size (assumed)")


def zone_yarns(design: Design) -> tuple[ZoneYarn, ...]:
    """The design's knit zones as the knit plan's yarns."""
    m, length = design.machine, design.petal_length
    return tuple(ZoneYarn(index=k, code=ZONE + k, carrier=zone_carrier(m, k), yarn=z.yarn,
                          denier=m.body_denier if z.denier is None else z.denier, plies=z.knit.plies,
                          stitch=z.stitch, courses=(z.start * length, z.end * length))
                 for k, z in enumerate(design.knit_zones))


@dataclass
class _PetalDrawing:
    """One petal's stitch map and what is drawn on it; pocket numbers run on from ``first``."""

    petal: int
    first: int
    s0: float
    t0: float
    grid: np.ndarray
    """(courses, needles) stitch codes."""
    region: np.ndarray
    """Pocket patch of each stitch (-1: none)."""
    tube: np.ndarray
    """Pocket tube of each stitch (-1: none)."""
    pockets: list[Pocket]
    group: list[int]
    """Each pocket's patch (petal-local)."""


def _draw_petal(pattern: StrutPattern, design: Design, p: int, piece: np.ndarray, first: int) -> _PetalDrawing:
    """The body, then each pocket's reinforcement and tube, on petal ``p``'s stitch map."""
    m = design.machine
    ends, local, rects, s0, t0, n_c, n_n = _frame(pattern, design, p, piece)
    grid = np.full((n_c, n_n), WASTE if m.outside == "waste_yarn" else EMPTY, dtype=np.uint8)
    _fill(grid, _spans(grid.shape, piece, s0, t0, m), BODY)
    if design.knit_zones:  # each course of a zone's band in its knit (the course's centre decides)
        course_s = s0 + (np.arange(n_c) + 0.5) * m.course_height
        zone = design.zone_of(course_s)
        for r in np.flatnonzero(zone).tolist():
            grid[r][grid[r] == BODY] = ZONE + int(zone[r]) - 1
    region = np.full((n_c, n_n), -1, dtype=np.int32)
    tube = np.full((n_c, n_n), -1, dtype=np.int32)
    pockets = []
    outers, inners = [], []
    for k, (tube_rect, reinf) in enumerate(rects):
        centre = (int((local[k, 0] - s0) // m.course_height), int((local[k, 1] - t0) // m.wale_width))
        outers.append(_spans(grid.shape, reinf, s0, t0, m))
        inners.append(_spans(grid.shape, tube_rect, s0, t0, m) or [(centre[0], centre[1], centre[1])])
        pockets.append(Pocket(
            end=int(ends[k]), strut=int(ends[k] // 2), petal=p, centre=centre,
            kind="course" if pattern.kind[pattern.strut_of(ends[k])] == COURSE else "wale",
            courses=(inners[k][0][0], inners[k][-1][0]),
            needles=(min(a for _, a, _ in inners[k]), max(b for _, _, b in inners[k])),
        ))
    # tubes: one pocket each, never touching another
    for k, spans in enumerate(inners):
        for r, a, b in spans:
            near = tube[r, max(0, a - 1):b + 2]
            clash = near[(near >= 0) & (near != first + k)]
            if clash.size:
                raise KnitPlanError(
                    f"petal {p + 1}: the pockets of strut ends {pockets[int(clash[0]) - first].end} and "
                    f"{int(ends[k])} overlap at course {r}: the strut ends are closer than a pocket")
            tube[r, a:b + 1] = first + k
    # reinforcements: pockets closer than their reinforcement share one patch and one carrier
    group = _patches(region, outers, inners, first)
    for k in range(len(rects)):
        _fill(grid, outers[k], REINFORCEMENT)
    for k in range(len(rects)):
        _fill(grid, inners[k], POCKET)
    return _PetalDrawing(p, first, s0, t0, grid, region, tube, pockets, group)


def _cut_sections(d: _PetalDrawing, m: MachineProfile, zones: tuple[ZoneYarn, ...] = ()
                  ) -> tuple[list[Section], dict[tuple[int, int], str], tuple[int, int]]:
    """Bands of equal courses, strips of equal needles, a seam allowance both sides of each cut.
    Returns the sections, their names by (band, strip) and (bands, strips)."""
    n_c, n_n = d.grid.shape
    n_bands, n_strips, allow_c, allow_n = _layout(n_c, n_n, m)
    names: dict[tuple[int, int], str] = {}
    sections = []
    for band in range(n_bands):
        for strip in range(n_strips):
            c_lo = max(0, band * n_c // n_bands - (allow_c if band else 0))
            c_hi = min(n_c, (band + 1) * n_c // n_bands + (allow_c if band < n_bands - 1 else 0))
            n_lo = max(0, strip * n_n // n_strips - (allow_n if strip else 0))
            n_hi = min(n_n, (strip + 1) * n_n // n_strips + (allow_n if strip < n_strips - 1 else 0))
            name = _section_name(d.petal, band, n_bands, strip, n_strips)
            names[band, strip] = name
            sections.append(_section(d, m, name, band, strip, (c_lo, c_hi), (n_lo, n_hi), zones))
    return sections, names, (n_bands, n_strips)


def _section(d: _PetalDrawing, m: MachineProfile, name: str, band: int, strip: int,
             courses: tuple[int, int], needles: tuple[int, int], zones: tuple[ZoneYarn, ...] = ()) -> Section:
    """One section of a petal: its part of the maps, its pockets and carriers. A pocket cut by the
    section's boundary belongs to the section holding its centre (``d.pockets`` records it)."""
    (c_lo, c_hi), (n_lo, n_hi) = courses, needles
    first = d.first
    sub = d.grid[c_lo:c_hi, n_lo:n_hi].copy()
    sub_region = d.region[c_lo:c_hi, n_lo:n_hi].copy()
    sub_tube = d.tube[c_lo:c_hi, n_lo:n_hi].copy()
    groups = sorted(set(np.unique(sub_region[sub_region >= 0]).tolist()))
    members = {first + g: [pk.end for k, pk in enumerate(d.pockets) if d.group[k] == g] for g in set(d.group)}
    carriers = _assign_carriers(name, sub_region, groups, members, m, c_lo)
    sec_pockets = []
    for i in sorted(set(np.unique(sub_tube[sub_tube >= 0]).tolist())):
        pk = d.pockets[i - first]
        home = c_lo <= pk.centre[0] < c_hi and n_lo <= pk.centre[1] < n_hi
        carrier = carriers[first + d.group[i - first]]
        if home:
            d.pockets[i - first] = replace(pk, carrier=carrier, section=name)
        sec_pockets.append(replace(pk, carrier=carrier, section=name))
    yarns = {BODY_CARRIER: "body"}
    if m.outside == "waste_yarn":
        yarns.update({WASTE_LEFT: "waste", WASTE_RIGHT: "waste"})
    yarns.update({c: "pocket" for c in sorted(set(carriers.values()))})
    present = tuple(z for z in zones if (sub == z.code).any())
    yarns.update({z.carrier: z.key for z in present})
    return Section(name=name, petal=d.petal, band=band, strip=strip, courses=courses, needles=needles,
                   map=sub, tube=sub_tube, region=sub_region, pockets=sec_pockets, carriers=yarns,
                   patch_carriers=carriers, zones=present)


def _cut_seams(grid: np.ndarray, names: dict[tuple[int, int], str], layout: tuple[int, int],
               m: MachineProfile) -> list[Seam]:
    """The seams between a petal's sections, each as long as the fabric it joins."""
    n_c, n_n = grid.shape
    n_bands, n_strips = layout
    seams = []
    for band in range(n_bands):
        for strip in range(n_strips):
            cols = slice(strip * n_n // n_strips, (strip + 1) * n_n // n_strips)
            rows = slice(band * n_c // n_bands, (band + 1) * n_c // n_bands)
            if band + 1 < n_bands:
                cut = np.isin(grid[(band + 1) * n_c // n_bands, cols], FABRIC).sum()
                seams.append(Seam(names[band, strip], "top", names[band + 1, strip], "bottom",
                                  float(cut * m.wale_width), "cut"))
            if strip + 1 < n_strips:
                cut = np.isin(grid[rows, (strip + 1) * n_n // n_strips], FABRIC).sum()
                seams.append(Seam(names[band, strip], "right", names[band, strip + 1], "left",
                                  float(cut * m.course_height), "cut"))
    return seams


def _hub_darts(design: Design, sections: list[Section], n_petals: int) -> list[Seam]:
    """Neighbouring petals' hub sides sewn together."""
    if not (design.hub_radius > 0 and n_petals > 1):
        return []
    side = math.hypot(design.hub_radius, design.petal_base_width / 2)
    seams = []
    for p in range(n_petals):
        q = (p + 1) % n_petals
        here = next(s.name for s in sections if s.petal == p)
        there = next(s.name for s in sections if s.petal == q)
        seams.append(Seam(here, "hub-left side", there, "hub-right side", side, "dart"))
    return seams


def _patches(region: np.ndarray, outers: list[list[tuple[int, int, int]]],
             inners: list[list[tuple[int, int, int]]], first: int) -> list[int]:
    """Paint each pocket's reinforcement and tube into ``region``; pockets that touch join one
    patch (union-find). Returns each pocket's patch (its lowest-numbered member, petal-local) and
    leaves ``region`` holding ``first + patch``."""
    parent = list(range(len(outers)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for k in range(len(outers)):
        for r, a, b in outers[k] + inners[k]:
            near = region[r, max(0, a - 1):b + 2]
            for o in np.unique(near[near >= 0]).tolist():
                ra, rb = root(int(o) - first), root(k)
                parent[max(ra, rb)] = min(ra, rb)
            region[r, a:b + 1] = first + k
    group = [root(k) for k in range(len(outers))]
    painted = region >= 0
    region[painted] = first + np.array(group, dtype=np.int32)[region[painted] - first]
    return group


def _frame(pattern: StrutPattern, design: Design, p: int, piece: FloatArray
           ) -> tuple[IntArray, FloatArray, list[tuple[FloatArray, FloatArray]], float, float, int, int]:
    """Petal p's strut ends, their petal coordinates, pocket rectangles, and its stitch grid:
    the corner (s0, t0) and the courses and needles that hold the piece and every pocket."""
    m = design.machine
    ends = np.flatnonzero(pattern.end_petal == p)
    local = to_local(pattern.ends[ends], pattern.axes[p], design.hub_radius)
    rects = _pocket_rects(design, ends, local)
    pts = np.vstack([piece, *[r for _, r in rects]])
    s0, t0 = float(pts[:, 0].min()), float(pts[:, 1].min())
    n_c = int(math.ceil((float(pts[:, 0].max()) - s0) / m.course_height))
    n_n = int(math.ceil((float(pts[:, 1].max()) - t0) / m.wale_width))
    return ends, local, rects, s0, t0, n_c, n_n


def _layout(n_c: int, n_n: int, m: MachineProfile) -> tuple[int, int, int, int]:
    """(bands, strips, course allowance, needle allowance) of a petal grid."""
    allow_c = int(math.ceil(m.seam_allowance / m.course_height))
    allow_n = int(math.ceil(m.seam_allowance / m.wale_width))
    return _pieces(n_c, m.courses_per_section, allow_c), _pieces(n_n, m.usable_needles, allow_n), allow_c, allow_n


def _section_name(p: int, band: int, n_bands: int, strip: int, n_strips: int) -> str:
    return (f"petal-{p + 1}" + ("" if n_bands == 1 else "-" + _band_name(band, n_bands))
            + ("" if n_strips == 1 else f"-strip-{strip + 1}"))


def section_names(pattern: StrutPattern, design: Design) -> list[str]:
    """The names ``knit_plan`` gives the sections, without drawing a stitch."""
    piece = petal_piece(design)
    out = []
    for p in range(len(pattern.axes)):
        *_, n_c, n_n = _frame(pattern, design, p, piece)
        n_bands, n_strips, _, _ = _layout(n_c, n_n, design.machine)
        out += [_section_name(p, b, n_bands, s, n_strips) for b in range(n_bands) for s in range(n_strips)]
    return out


def _band_name(band: int, n: int) -> str:
    if n == 2:
        return ("upper", "lower")[band]  # course 0 is at the hub: the first band is the upper
    return f"band-{band + 1}"


def _pieces(size: int, limit: int, allowance: int) -> int:
    n = max(1, math.ceil(size / limit))
    while n < size and math.ceil(size / n) + 2 * allowance * (n > 1) > limit:
        n += 1
    return n


def _assign_carriers(section: str, region: np.ndarray, groups: list[int], members: dict[int, list[int]],
                     m: MachineProfile, c_offset: int) -> dict[int, int]:
    """Pocket patch -> carrier number, by interval colouring over the section's courses."""
    pool = pocket_carriers(m)
    spans = []
    for g in groups:
        rows = np.flatnonzero((region == g).any(axis=1))
        spans.append((int(rows[0]), int(rows[-1]), g))
    spans.sort()
    free_at: dict[int, int] = {c: -1 for c in pool}  # last course of the carrier's latest patch
    active: list[tuple[int, int, int]] = []
    out = {}
    for lo, hi, g in spans:
        active = [a for a in active if a[0] >= lo]
        choice = next((c for c in pool if free_at[c] < lo), None)
        if choice is None:
            clash = sorted([a[2] for a in active] + [g])
            names = "; ".join("strut end" + ("s " if len(members[c]) > 1 else " ")
                              + ", ".join(map(str, members[c])) for c in clash)
            raise KnitPlanError(
                f"{section}: course {lo + c_offset} crosses {len(clash)} pocket patches, the profile has "
                f"{m.pockets_per_course} pocket carriers (pockets_per_course): {names}")
        out[g] = choice
        free_at[choice] = hi
        active.append((hi, choice, g))
    return out
