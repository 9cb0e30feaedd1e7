"""Flat, before any form-finding: can the petals be knitted? (paper Sec. 2.2, Fig. 6)

Each strut end is a pocket, a rectangle ``pocket_length`` along its strut by ``pocket_width``
across. In a petal's knitting frame courses run across the petal and wales along it, so a
pocket occupies the courses of its extent along the petal axis. Metrics:

- ``petal_width``: the widest petal, outline or pockets, m;
- ``max_pockets_per_course``: the most pockets any one course of a petal crosses, each with its
  reinforcement margin (the courses its carrier is busy): the yarn carrier limit;
- ``pocket_intersections``: the paper's criterion: the course-wise lines along the upper and
  lower edge of each pocket, counting every other pocket of the same petal that a line passes
  through;
- ``n_knit_sections``: sections needed so each fits the bed width and the data input limit;
- ``pocket_overlaps``: pairs of pockets (``pocket_length`` x ``pocket_width`` along their struts,
  centred on the strut ends) closer than ``pocket_clearance``: two pockets cannot share fabric;
- ``fabricable``: width within the bed, pockets per course within the carrier limit, no overlaps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from core.shell.design import Design
from core.shell.pattern import StrutPattern, to_local
from core.types import FloatArray

__all__ = [
    "Fabrication", "count_intersections", "count_overlaps", "fabrication", "pocket_extents", "pocket_rectangles",
    "pockets_per_course",
]


@dataclass(frozen=True)
class Fabrication:
    petal_width: float
    petal_length: float
    max_pockets_per_course: int
    pocket_intersections: int
    n_knit_sections: int
    pocket_overlaps: int
    fabricable: bool
    reasons: list[str] = field(default_factory=list)

    def metrics(self) -> dict[str, object]:
        return {
            "petal_width": self.petal_width,
            "max_pockets_per_course": self.max_pockets_per_course,
            "pocket_intersections": self.pocket_intersections,
            "n_knit_sections": self.n_knit_sections,
            "pocket_overlaps": self.pocket_overlaps,
            "fabricable": self.fabricable,
        }


def pocket_extents(pattern: StrutPattern, design: Design) -> tuple[FloatArray, FloatArray]:
    """(2S, 2) along-petal ranges [s_lo, s_hi] and (2S, 2) across ranges [t_lo, t_hi] of every pocket."""
    m = design.machine
    s_rng = np.zeros((len(pattern.ends), 2))
    t_rng = np.zeros((len(pattern.ends), 2))
    for p in range(len(pattern.axes)):
        ends = np.flatnonzero(pattern.end_petal == p)
        local = to_local(pattern.ends[ends], pattern.axes[p], design.hub_radius)
        a, b = local[0::2], local[1::2]
        direction = b - a
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        c, s = np.abs(direction[:, 0]), np.abs(direction[:, 1])
        half_s = np.repeat(0.5 * (c * m.pocket_length + s * m.pocket_width), 2)
        half_t = np.repeat(0.5 * (s * m.pocket_length + c * m.pocket_width), 2)
        s_rng[ends] = np.c_[local[:, 0] - half_s, local[:, 0] + half_s]
        t_rng[ends] = np.c_[local[:, 1] - half_t, local[:, 1] + half_t]
    return s_rng, t_rng


def pockets_per_course(s_ranges: FloatArray) -> int:
    """Largest number of open intervals (s_lo, s_hi) any one course line passes through."""
    if len(s_ranges) == 0:
        return 0
    events = np.r_[np.c_[s_ranges[:, 0], np.ones(len(s_ranges))], np.c_[s_ranges[:, 1], -np.ones(len(s_ranges))]]
    # at equal positions close before opening: touching pockets share no course
    order = np.lexsort((events[:, 1], events[:, 0]))
    return int(np.max(np.cumsum(events[order, 1])))


def count_intersections(s_ranges: FloatArray) -> int:
    """Pocket-edge lines (at s_lo and s_hi of each pocket) passing through another pocket."""
    lines = s_ranges.reshape(-1)
    owner = np.repeat(np.arange(len(s_ranges)), 2)
    inside = (s_ranges[None, :, 0] < lines[:, None]) & (lines[:, None] < s_ranges[None, :, 1])
    inside[np.arange(len(lines)), owner] = False
    return int(inside.sum())


def pocket_rectangles(pattern: StrutPattern, design: Design) -> FloatArray:
    """(2S, 4, 2) flat corners of every pocket, centred on its strut end, long side along the strut."""
    m = design.machine
    a, b = pattern.ends[0::2], pattern.ends[1::2]
    d = (b - a) / np.linalg.norm(b - a, axis=1)[:, None]
    d = np.repeat(d, 2, axis=0)
    n = np.c_[-d[:, 1], d[:, 0]]
    u, v = 0.5 * m.pocket_length * d, 0.5 * m.pocket_width * n
    c = pattern.ends
    return np.stack([c - u - v, c + u - v, c + u + v, c - u + v], axis=1)


def count_overlaps(rects: FloatArray, clearance: float) -> int:
    """Pairs of convex quadrilaterals closer than ``clearance`` (separating-axis test)."""
    if len(rects) < 2:
        return 0
    # only pairs whose circumscribed circles come within the clearance can be closer than it
    centre = rects.mean(axis=1)
    radius = np.linalg.norm(rects - centre[:, None, :], axis=2).max(axis=1)
    i, j = np.triu_indices(len(rects), 1)
    near = np.linalg.norm(centre[i] - centre[j], axis=1) < radius[i] + radius[j] + clearance
    i, j = i[near], j[near]
    if i.size == 0:
        return 0
    edges = np.roll(rects, -1, axis=1) - rects
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)[:, :2]  # two axes per rectangle
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    axes = np.concatenate([normals[i], normals[j]], axis=1)  # (P, 4, 2)
    pi = np.einsum("pkd,pcd->pkc", axes, rects[i])
    pj = np.einsum("pkd,pcd->pkc", axes, rects[j])
    gap = np.maximum(pj.min(-1) - pi.max(-1), pi.min(-1) - pj.max(-1))
    return int((gap.max(axis=1) < clearance).sum())


def fabrication(pattern: StrutPattern, design: Design) -> Fabrication:
    m = design.machine
    s_rng, t_rng = pocket_extents(pattern, design)
    width = length = 0.0
    most = crossings = sections = overlaps = 0
    rects = pocket_rectangles(pattern, design)
    for p in range(len(pattern.axes)):
        ends = np.flatnonzero(pattern.end_petal == p)
        w = max(max(design.petal_base_width, design.petal_tip_width),
                float(t_rng[ends, 1].max() - t_rng[ends, 0].min()))
        lo = min(-design.hub_radius, float(s_rng[ends, 0].min()))  # the piece holds its hub triangle
        hi = max(design.petal_length, float(s_rng[ends, 1].max()))
        width, length = max(width, w), max(length, hi - lo)
        # a pocket's carrier also knits its reinforcement: it is busy over the pocket's courses
        # plus the margin each side (and half a course for rounding to whole courses)
        busy = s_rng[ends] + np.array([-1.0, 1.0]) * (m.reinforcement_margin + 0.5 * m.course_height)
        most = max(most, pockets_per_course(busy))
        crossings += count_intersections(s_rng[ends])
        overlaps += count_overlaps(rects[ends], m.pocket_clearance)
        section_length = m.courses_per_section * m.course_height
        sections += math.ceil(w / m.bed_width - 1e-12) * math.ceil((hi - lo) / section_length - 1e-12)
    reasons = []
    if width > m.bed_width:
        reasons.append(f"petal_width {width:.3f} m exceeds the usable bed width {m.bed_width:.3f} m")
    if most > m.pockets_per_course:
        reasons.append(f"max_pockets_per_course {most} exceeds the carrier limit {m.pockets_per_course}")
    if overlaps:
        reasons.append(f"pocket_overlaps: {overlaps} pairs of pockets closer than pocket_clearance "
                       f"{m.pocket_clearance * 1e3:.3g} mm")
    return Fabrication(width, length, most, crossings, sections, overlaps, not reasons, reasons)
