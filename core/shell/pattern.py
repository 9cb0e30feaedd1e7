"""The strut pattern, reciprocal crosses tessellated in petal outlines (paper Fig. 2a-b).

Each strut unit is a cross of a course-wise and a wale-wise strut that do not touch (they share
no node; in the shell one lies over the other). Units sit on a rows x columns grid in each
petal, every other row shifted across by ``stagger`` and each column shifted along by
``column_offset``; the petal is arrayed radially. Everything here is
flat: the membrane as knitted, before the struts stretch it. Drawn lengths (pocket to pocket on
the flat membrane) are the physical lengths divided by the stretch.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from core.types import FloatArray, IntArray

__all__ = [
    "COURSE", "WALE", "Layout", "StrutPattern", "crossings", "inside_convex", "outline_violations", "petal_piece",
    "strut_pattern",
    "to_local",
]

COURSE = 0
WALE = 1


class Layout(Hashable, Protocol):
    """The parameters the strut layout reads (a :class:`core.shell.design.Design` is one).

    The pattern depends on these alone, so the design model can ask the pattern whether its
    layout fits the petal outline without a cycle between the two modules."""

    @property
    def n_petals(self) -> int: ...
    @property
    def hub_radius(self) -> float: ...
    @property
    def petal_length(self) -> float: ...
    @property
    def petal_base_width(self) -> float: ...
    @property
    def petal_tip_width(self) -> float: ...
    @property
    def rows(self) -> int: ...
    @property
    def columns(self) -> int: ...
    @property
    def row_spacing(self) -> float: ...
    @property
    def column_spacing(self) -> float: ...
    @property
    def stagger(self) -> float: ...
    @property
    def column_offset(self) -> float: ...
    @property
    def cross_angle(self) -> float: ...
    @property
    def course_strut_length(self) -> float: ...
    @property
    def wale_strut_lengths(self) -> tuple[float, ...]: ...
    @property
    def course_stretch(self) -> float: ...
    @property
    def wale_stretch(self) -> float: ...
    @property
    def feet(self) -> Literal["outer_row", "table", "none"]: ...
    def length_factor(self, row: int, column: int) -> float: ...


@dataclass(frozen=True, eq=False)
class StrutPattern:
    """Flat strut layout. Strut k has ends ``2k`` (start) and ``2k + 1`` (end)."""

    ends: FloatArray
    """(2S, 2) flat positions of the strut ends (pocket centres), m."""
    kind: IntArray
    """(S,) COURSE or WALE."""
    drawn_length: FloatArray
    """(S,) pocket-to-pocket distance on the flat membrane, m."""
    physical_length: FloatArray
    """(S,) strut length, m."""
    petal: IntArray
    """(S,) petal index."""
    row: IntArray
    column: IntArray
    feet: IntArray
    """Indices of the strut ends that stand on the ground."""
    outlines: FloatArray
    """(P, 4, 2) petal outlines, counter-clockwise: hub-right, tip-right, tip-left, hub-left."""
    axes: FloatArray
    """(P, 2) unit vector of each petal's axis (wale-wise, away from the centre)."""

    @property
    def n_struts(self) -> int:
        return int(self.kind.size)

    @property
    def end_petal(self) -> IntArray:
        return np.repeat(self.petal, 2)

    def strut_of(self, ends: IntArray) -> IntArray:
        """The strut each of ``ends`` belongs to."""
        return np.asarray(ends, dtype=np.int64) // 2

    def other_end(self, ends: IntArray) -> IntArray:
        """The far end of each of ``ends``' struts."""
        return np.asarray(ends, dtype=np.int64) ^ 1


def to_local(points: FloatArray, axis: FloatArray, hub_radius: float) -> FloatArray:
    """Petal coordinates (s along the axis from the hub edge, t across) of flat points."""
    normal = np.array([-axis[1], axis[0]])
    return np.c_[points @ axis - hub_radius, points @ normal]


def petal_piece(design: Layout) -> FloatArray:
    """A petal's knit piece in petal coordinates (s, t), counter-clockwise: the outline plus the
    hub triangle its hub edge closes with the centre (at s = -hub_radius)."""
    hb, tb, length = design.petal_base_width / 2, design.petal_tip_width / 2, design.petal_length
    corners = [(0.0, -hb), (length, -tb), (length, tb), (0.0, hb)]
    if design.hub_radius > 0:
        corners = [(-design.hub_radius, 0.0), *corners]
    return np.array(corners, dtype=float)


@functools.lru_cache(maxsize=16)
def strut_pattern(design: Layout) -> StrutPattern:
    """Lay out every strut of the design on the flat membrane.

    Designs are frozen and hashable, so the layout is kept for the last few: validating a design
    (which checks the layout) and evaluating it then lay it out once. Its arrays are read-only."""
    d = design
    ang = math.radians(d.cross_angle)
    wale_dir = np.array([math.cos(ang), math.sin(ang)])
    course_dir = np.array([-math.sin(ang), math.cos(ang)])
    ends, kind, drawn, phys, petal, row, col, feet = [], [], [], [], [], [], [], []
    axes, outlines = [], []
    for p in range(d.n_petals):
        theta = 2 * math.pi * p / d.n_petals
        axis = np.array([math.cos(theta), math.sin(theta)])
        normal = np.array([-axis[1], axis[0]])
        axes.append(axis)

        def glob(s: float, t: float, axis: np.ndarray = axis, normal: np.ndarray = normal) -> np.ndarray:
            return (d.hub_radius + s) * axis + t * normal

        hb, tb = d.petal_base_width / 2, d.petal_tip_width / 2
        outlines.append([glob(0, -hb), glob(d.petal_length, -tb), glob(d.petal_length, tb), glob(0, hb)])
        for a in range(d.rows):
            s = d.petal_length / 2 + (a - (d.rows - 1) / 2) * d.row_spacing
            shift = 0.5 * d.stagger * d.column_spacing * (1 if a % 2 else -1) if d.columns > 1 else 0.0
            for b in range(d.columns):
                t = (b - (d.columns - 1) / 2) * d.column_spacing + shift
                s_b = s + (b - (d.columns - 1) / 2) * d.column_offset * d.row_spacing / max(d.columns, 1)
                grade = d.length_factor(a, b)
                wale_len = grade * d.wale_strut_lengths[b % len(d.wale_strut_lengths)]
                for k, direction, length, stretch in (
                    (COURSE, course_dir, grade * d.course_strut_length, d.course_stretch),
                    (WALE, wale_dir, wale_len, d.wale_stretch),
                ):
                    half = 0.5 * length / stretch
                    ds, dt = direction * half
                    ends += [glob(s_b - ds, t - dt), glob(s_b + ds, t + dt)]
                    kind.append(k)
                    drawn.append(length / stretch)
                    phys.append(length)
                    petal.append(p)
                    row.append(a)
                    col.append(b)
                    if k == WALE and a == d.rows - 1 and d.feet == "outer_row":
                        feet.append(len(ends) - 1 if ds >= 0 else len(ends) - 2)
    arrays: dict[str, np.ndarray] = dict(
        ends=np.array(ends), kind=np.array(kind), drawn_length=np.array(drawn),
        physical_length=np.array(phys), petal=np.array(petal), row=np.array(row),
        column=np.array(col), feet=np.array(feet, dtype=np.int64), outlines=np.array(outlines),
        axes=np.array(axes),
    )
    for arr in arrays.values():
        arr.flags.writeable = False  # shared through the cache
    return StrutPattern(**arrays)


def crossings(pattern: StrutPattern) -> tuple[IntArray, FloatArray]:
    """Pairs of struts of one petal whose flat lines cross: (K, 2) strut indices (the lower first) and
    (K, 2) the crossing's place along each, 0 at its start end and 1 at its other end."""
    pairs, where = [], []
    ends = pattern.ends
    for p in range(len(pattern.axes)):
        struts = np.flatnonzero(pattern.petal == p)
        for n, i in enumerate(struts):
            a0, a1 = ends[2 * i], ends[2 * i + 1]
            for j in struts[n + 1:]:
                b0, b1 = ends[2 * j], ends[2 * j + 1]
                u, w, e = a1 - a0, b1 - b0, b0 - a0
                den = u[0] * w[1] - u[1] * w[0]
                if abs(den) <= 1e-12 * float(np.linalg.norm(u) * np.linalg.norm(w)):
                    continue  # parallel
                s = (e[0] * w[1] - e[1] * w[0]) / den
                t = (e[0] * u[1] - e[1] * u[0]) / den
                if 0.0 < s < 1.0 and 0.0 < t < 1.0:
                    pairs.append((int(i), int(j)))
                    where.append((float(s), float(t)))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2), np.array(where, dtype=float).reshape(-1, 2)


def inside_convex(points: FloatArray, poly: FloatArray, tol: float) -> np.ndarray:
    area2 = np.sum(poly[:, 0] * np.roll(poly[:, 1], -1) - np.roll(poly[:, 0], -1) * poly[:, 1])
    sign = 1.0 if area2 >= 0 else -1.0
    ok = np.ones(len(points), dtype=bool)
    for a, b in zip(poly, np.roll(poly, -1, axis=0), strict=True):
        edge = b - a
        cross = edge[0] * (points[:, 1] - a[1]) - edge[1] * (points[:, 0] - a[0])
        ok &= sign * cross >= -tol * np.linalg.norm(edge)
    return ok


def outline_violations(design: Layout) -> list[str]:
    """Strut ends (pocket centres) that fall outside their petal outline, as messages."""
    pattern = strut_pattern(design)
    out = []
    for p in range(len(pattern.axes)):
        ends = np.flatnonzero(pattern.end_petal == p)
        ok = inside_convex(pattern.ends[ends], pattern.outlines[p], 1e-9)
        for e in ends[~ok][:3]:
            s = e // 2
            out.append(f"the {('course', 'wale')[pattern.kind[s]]} strut of unit (row {pattern.row[s]}, "
                       f"column {pattern.column[s]}) ends outside the petal outline")
        if p == 0 and out:
            break
    return out
