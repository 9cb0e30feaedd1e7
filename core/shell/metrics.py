"""The score card of a form-found shell (SI units; names documented in docs/guide/design-model.md).

Openings: between adjacent petals, on the vertical half-plane at the bisecting angle, the clear
height is the lowest point where the membrane (any cable or strut) crosses that half-plane;
a free knit edge (a cable of one triangle) is not a straight chord there but sags into its
membrane as a tension-only edge does: a circular arc of radius ``R = F / t`` (F the edge's force,
t the tension per width of the knit beside it, the force over the tributary width of the
triangle's other cable edges; Otto, *Tensile Structures* vol. 1, the free edge's
``R = S / p`` ; Bletzinger et al. 2005, cutting-edge form finding), drawn as a parabola
of sagitta ``L^2 / (8 R)``, at most L / 2, in the plane of its triangle;
the opening width is the distance between the nearest feet of the two petals, and the clear width
at head height is the free span at ``head_height`` in the vertical plane through those two feet
(between the innermost membrane crossings below that height on either side of the middle; zero
when the crown is lower). ``footprint_diameter`` is twice the largest foot radius (what the paper's
"about 4 m" measures: the plan on the ground); ``overhang_diameter`` twice the largest radius of any
node (the shell's plan, wider where it overhangs its feet). Curvatures are
chord-and-height arc curvatures as the paper measured them, ``8 h / (c^2 + 4 h^2)``, h the
largest distance of the membrane from the chord: wale-wise over the full arch in the vertical
plane of a petal's axis, foot to foot (the petal's feet and their mirror image across the shell's
axis: chord twice the feet's radius, since a petal has no opposite petal on an odd shell; h the
highest point where the members cross that plane: the arch from the ground, never negative), course-wise
across the petal's middle row (signed: positive where the row bulges to the petal's upper side, a dome's,
negative where it sags, a bowl's); and the principal curvatures of a quadratic fitted to the membrane around the apex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.engine import SolveResult
from core.shell.cable_net import CableNet
from core.shell.design import Design
from core.shell.model import ShellModel, edge_index, tributary_widths
from core.shell.pattern import StrutPattern, to_local
from core.types import GRAVITY, FloatArray

__all__ = ["Extrapolation", "SideView", "form_metrics", "knit_tension", "richardson", "shape_metrics", "side_view"]


@dataclass(frozen=True)
class Extrapolation:
    """A metric's limit as the mesh is refined, from its values on the finest levels."""

    value: float
    """The extrapolated limit (the finest value when no order is observed)."""
    error: float
    """The estimated error of the finest level's value, ``|finest - limit|`` (its units)."""
    order: float | None
    """The observed order of convergence p (error ~ h^p), None when the values do not show one."""


def richardson(values: list[float], ratio: float = 2.0) -> Extrapolation:
    """Richardson extrapolation of values on meshes refined by ``ratio``, coarsest first.

    With three values f3, f2, f1 (h, h / r, h / r^2) converging monotonically, the observed order is
    ``p = ln((f3 - f2) / (f2 - f1)) / ln r`` and the limit ``f1 + (f1 - f2) / (r^p - 1)`` (Richardson
    1911; Roache, *Verification and Validation in Computational Science and Engineering*, 1998,
    the generalized Richardson extrapolation behind the grid convergence index). Where they do not
    (two values, differences of opposite sign, or no change), the error is the last change
    ``|f1 - f2|``, and no order.
    """
    if len(values) < 2:
        return Extrapolation(values[-1] if values else 0.0, 0.0, None)
    f1, f2 = values[-1], values[-2]
    last = abs(f1 - f2)
    if len(values) >= 3:
        f3 = values[-3]
        d_coarse, d_fine = f2 - f3, f1 - f2
        if d_coarse * d_fine > 0 and abs(d_fine) < abs(d_coarse):
            p = math.log(abs(d_coarse) / abs(d_fine)) / math.log(ratio)
            limit = f1 + d_fine / (ratio**p - 1.0)
            return Extrapolation(limit, abs(f1 - limit), p)
    return Extrapolation(f1, last, None)


def knit_tension(cable_forces: FloatArray, width: FloatArray) -> float:
    """The largest tension per width in the knit, N/m: each strip's force over its tributary width (a
    strip of no width carries nothing). Unlike a cable's force it does not shrink as the net is refined."""
    ok = width > 1e-9
    return float(np.max(np.maximum(cable_forces[ok], 0.0) / width[ok], initial=0.0))


def _arc_curvature(chord: float, height: float) -> float:
    denom = chord * chord + 4 * height * height
    return 8 * height / denom if denom > 0 else 0.0


@dataclass(frozen=True)
class SideView:
    """A piece seen from the side, as a person measures a model on a table: the top line of its silhouette
    along an axis, its chord, and the height of its middle above the chord (negative: below it, a trough)."""

    chord: float
    """m: the extent of the piece along the axis."""
    height: float
    """m, signed: the silhouette's middle above (+) or below (-) the straight line between its two ends."""

    @property
    def curvature(self) -> float:
        """1/m, signed: the circle through the chord's ends and the middle, 8 h / (c^2 + 4 h^2) (the paper's
        chord-and-height curvature, Sec. 4.1)."""
        return 8.0 * self.height / (self.chord ** 2 + 4.0 * self.height ** 2) if self.chord > 0 else 0.0


def side_view(x: FloatArray, axis: FloatArray, band: float = 0.005) -> SideView:
    """The side view of the points ``x`` looking across the horizontal ``axis``. The silhouette's top line is
    the highest point of each slice ``band`` of the extent wide, joined straight across empty slices; the chord
    joins its two ends, the height is its middle above that line."""
    a = np.asarray(axis, dtype=float)[:2]
    a = a / np.linalg.norm(a)
    s = x[:, :2] @ a
    lo, hi = float(s.min()), float(s.max())
    chord = hi - lo
    if chord <= 0:
        return SideView(0.0, 0.0)
    bins = max(3, int(np.ceil(1.0 / band)))
    k = np.minimum(((s - lo) / chord * bins).astype(np.int64), bins - 1)
    order = np.lexsort((x[:, 2], k))  # by slice, then height: each slice's top is its last
    last = np.r_[k[order][1:] != k[order][:-1], True]
    ts, tz = (s[order][last] - lo) / chord, x[order, 2][last]  # the top line through each slice's top point
    if len(ts) < 2:
        return SideView(chord, 0.0)
    middle = float(np.interp(0.5, ts, tz))
    # its ends carried out straight to the extent's ends from the end slices' tops
    left = tz[0] - (tz[1] - tz[0]) * ts[0] / (ts[1] - ts[0])
    right = tz[-1] + (tz[-1] - tz[-2]) * (1.0 - ts[-1]) / (ts[-1] - ts[-2])
    return SideView(chord, middle - 0.5 * (float(left) + float(right)))


def _section(x: FloatArray, edges: np.ndarray, angle: float, centre: FloatArray | None = None) -> FloatArray:
    """Where the members cross the vertical half-plane from ``centre`` (default the origin) at
    ``angle``: (distance along it, height) of each crossing."""
    c = np.zeros(2) if centre is None else centre
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    a, b = x[edges[:, 0]], x[edges[:, 1]]
    sa, sb = (a[:, :2] - c) @ n, (b[:, :2] - c) @ n
    cross = (sa * sb < 0) | (sa == 0) | (sb == 0)
    denom = np.where(sa - sb == 0, 1.0, sa - sb)
    u = np.clip(sa / denom, 0.0, 1.0)
    p = a + (b - a) * u[:, None]
    r = (p[:, :2] - c) @ d
    ahead = cross & (r > 0)
    return np.c_[r[ahead], p[ahead, 2]]


def _opening(x: FloatArray, edges: np.ndarray, angle: float) -> float:
    """Lowest crossing of the members with the vertical half-plane at ``angle``."""
    hits = _section(x, edges, angle)[:, 1]
    return float(hits.min()) if hits.size else 0.0


def _clear_width(x: FloatArray, edges: np.ndarray, a: FloatArray, b: FloatArray, height: float) -> float:
    """Free span at ``height`` in the vertical plane through feet a and b (see the module)."""
    along = b[:2] - a[:2]
    span = float(np.linalg.norm(along))
    if span <= 0:
        return 0.0
    d = along / span
    n = np.array([-d[1], d[0]])
    p, q = x[edges[:, 0]], x[edges[:, 1]]
    sp, sq = (p[:, :2] - a[:2]) @ n, (q[:, :2] - a[:2]) @ n
    cross = (sp * sq < 0) | (sp == 0) | (sq == 0)
    u = np.clip(sp / np.where(sp - sq == 0, 1.0, sp - sq), 0.0, 1.0)
    hit = p + (q - p) * u[:, None]
    s = (hit[:, :2] - a[:2]) @ d
    inside = cross & (s > 0) & (s < span)
    low = inside & (hit[:, 2] <= height)
    mid = 0.5 * span
    left = s[low & (s <= mid)]
    right = s[low & (s > mid)]
    crown = hit[inside & (np.abs(s - mid) <= 0.1 * span), 2]
    if crown.size and crown.min() < height:
        return 0.0
    return float((right.min() if right.size else span) - (left.max() if left.size else 0.0))


def _apex_curvatures(x: FloatArray, radius: float) -> tuple[float, float]:
    apex = x[np.argmax(x[:, 2])]
    near = x[np.linalg.norm(x[:, :2] - apex[:2], axis=1) <= radius]
    if len(near) < 6:
        return 0.0, 0.0
    u, v = near[:, 0] - apex[0], near[:, 1] - apex[1]
    a = np.c_[u * u, u * v, v * v, u, v, np.ones_like(u)]
    coef = np.linalg.lstsq(a, near[:, 2], rcond=None)[0]
    hess = np.array([[2 * coef[0], coef[1]], [coef[1], 2 * coef[2]]])
    k = np.linalg.eigvalsh(-hess)  # positive for a dome
    return float(k[1]), float(k[0])


def _petal_curvatures(x: FloatArray, pattern: StrutPattern, p: int, foot: FloatArray, hub_radius: float,
                      centre: FloatArray, drawn: FloatArray, edges: np.ndarray) -> tuple[list[float], list[float]]:
    """Petal p's arc curvatures as the paper measured them (chord and height, see the module):
    wale-wise over the full arch through the shell's axis, course-wise across its middle; an
    empty list where the chord is degenerate. The course-wise one is signed: positive where the row bulges to
    the upper side of the petal (the normal of the plane fitted to its strut ends, turned up), negative where
    it sags."""
    ends = np.flatnonzero(pattern.end_petal == p)
    local = to_local(pattern.ends[ends], pattern.axes[p], hub_radius)
    xp = x[ends]
    wale, course = [], []
    axis = pattern.axes[p] / np.linalg.norm(pattern.axes[p])
    reach = float((foot[:2] - centre) @ axis)
    section = _section(drawn, edges, math.atan2(axis[1], axis[0]), centre)
    section = section[section[:, 0] <= reach]
    if reach > 0 and len(section):
        wale.append(_arc_curvature(2 * reach, max(0.0, float((section[:, 1] - foot[2]).max()))))
    mid = np.abs(local[:, 0] - np.median(local[:, 0])) <= 0.15 * np.ptp(local[:, 0])
    row = xp[mid]
    if len(row) >= 3:
        order = np.argsort(local[mid, 1])
        left, right = row[order[0]], row[order[-1]]
        chord2 = right - left
        c2 = float(np.linalg.norm(chord2))
        if c2 > 0:
            rel = row - left
            perp = rel - np.outer(rel @ chord2 / c2**2, chord2)
            far = int(np.argmax(np.linalg.norm(perp, axis=1)))
            # signed: positive where the row bulges to the upper side of the petal (its fitted plane's
            # normal turned up: convex to the outside, a dome's), negative where it sags (a bowl's)
            _, _, vt = np.linalg.svd(xp - xp.mean(axis=0), full_matrices=False)
            normal = vt[-1] if vt[-1, 2] >= 0.0 else -vt[-1]
            sign = -1.0 if float(perp[far] @ normal) < 0.0 else 1.0
            course.append(sign * _arc_curvature(c2, float(np.linalg.norm(perp[far]))))
    return wale, course


def _sagging_edges(x: FloatArray, pattern: StrutPattern, net: CableNet, forces: FloatArray, n_struts: int,
                   segments: int = 8, cable_forces: FloatArray | None = None
                   ) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """Nodes and members with every free knit edge drawn as its sagging arc (see the module), and
    each free edge's sagitta (m). ``cable_forces``: the cable members' forces, the net's edges first
    (default: the members after the first ``n_struts``)."""
    tri = net.triangles
    pairs = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    third = np.r_[tri[:, 2], tri[:, 0], tri[:, 1]]
    n_tri = len(tri)
    k = edge_index(net.edges, pairs)
    count = np.bincount(k[k >= 0], minlength=len(net.edges))
    width = tributary_widths(net.nodes, net.edges, tri)
    cable_f = (forces[n_struts:] if cable_forces is None else cable_forces)[:len(net.edges)]
    t_edge = np.where(width > 0, np.maximum(cable_f, 0.0) / np.where(width > 0, width, 1.0), 0.0)
    struts = np.c_[np.arange(0, 2 * n_struts, 2), np.arange(1, 2 * n_struts, 2)]
    keep = [struts, net.edges[count != 1]]
    points = [x]
    sags = []
    n = len(x)
    u = np.linspace(0.0, 1.0, segments + 1)[1:-1]
    for slot in np.flatnonzero((k >= 0) & (count[np.clip(k, 0, None)] == 1)):
        e = int(k[slot])
        a, b, c = x[pairs[slot, 0]], x[pairs[slot, 1]], x[third[slot]]
        chord = b - a
        length = float(np.linalg.norm(chord))
        # the triangle's other two sides: the slots of the same triangle's next two corner pairs
        others = k[[(slot + n_tri) % (3 * n_tri), (slot + 2 * n_tri) % (3 * n_tri)]]
        others = others[others >= 0]
        t = float(np.mean(t_edge[others])) if others.size else 0.0
        if length <= 0 or t <= 0:
            keep.append(net.edges[[e]])
            continue
        radius = max(float(cable_f[e]), 0.0) / t
        sag = min(0.5 * length, length**2 / (8 * radius)) if radius > 0 else 0.5 * length
        inward = (c - a) - chord * float((c - a) @ chord) / length**2
        norm = float(np.linalg.norm(inward))
        if norm <= 0:
            keep.append(net.edges[[e]])
            continue
        arc = a + np.outer(u, chord) + np.outer(4 * sag * u * (1 - u), inward / norm)
        arc[:, 2] = np.maximum(arc[:, 2], 0.0)  # an edge sagging towards the floor lies on it
        ids = np.r_[pairs[slot, 0], n + np.arange(len(arc)), pairs[slot, 1]]
        keep.append(np.c_[ids[:-1], ids[1:]])
        points.append(arc)
        n += len(arc)
        sags.append(sag)
    return np.vstack(points), np.vstack(keep), np.asarray(sags)


def form_metrics(pattern: StrutPattern, net: CableNet, result: SolveResult, n_struts: int,
                 hub_radius: float, head_height: float = 2.0, strut_forces: FloatArray | None = None,
                 cable_forces: FloatArray | None = None) -> dict[str, Any]:
    """The form's metrics. ``strut_forces`` / ``cable_forces``: one per strut and per cable when the
    struts are split at crossings (default: the members after the first ``n_struts``)."""
    x = result.nodes
    n_petals = len(pattern.axes)
    feet = pattern.feet
    drawn, edges, sags = _sagging_edges(x, pattern, net, result.forces, n_struts, cable_forces=cable_forces)
    foot_petal = pattern.end_petal[feet]
    centre = x[feet, :2].mean(axis=0) if len(feet) else np.zeros(2)
    heights, widths, clear, kw, kc = [], [], [], [], []
    for p in range(n_petals):
        q = (p + 1) % n_petals
        theta = math.atan2(pattern.axes[p][1], pattern.axes[p][0]) + math.pi / n_petals
        heights.append(_opening(drawn, edges, theta))
        fp, fq = x[feet[foot_petal == p]], x[feet[foot_petal == q]]
        gap = np.linalg.norm(fp[:, None, :] - fq[None, :, :], axis=2)
        widths.append(float(gap.min()) if gap.size else 0.0)
        if gap.size:
            i, j = np.unravel_index(int(np.argmin(gap)), gap.shape)
            clear.append(_clear_width(drawn, edges, fp[i], fq[j], head_height))
        else:
            clear.append(0.0)
        if not np.any(foot_petal == p):
            continue  # a loose piece: no feet to measure the arches from
        wale, course = _petal_curvatures(x, pattern, p, x[feet[foot_petal == p]].mean(axis=0), hub_radius,
                                         centre, drawn, edges)
        kw += wale
        kc += course
    forces = result.forces
    strut_f = forces[:n_struts] if strut_forces is None else strut_forces
    cable_f = forces[n_struts:] if cable_forces is None else cable_forces
    tri = net.triangles
    area = 0.5 * np.linalg.norm(np.cross(x[tri[:, 1]] - x[tri[:, 0]], x[tri[:, 2]] - x[tri[:, 0]]), axis=1).sum()
    free = np.ones(len(x), dtype=bool)
    free[feet] = False
    skin = x[:net.n_nodes]  # the membrane's nodes (crossing nodes lie inside it)
    k1, k2 = _apex_curvatures(skin, 0.25 * float(np.ptp(skin[:, 0])))
    return {
        "apex_height": float(skin[:, 2].max()),
        "footprint_diameter": float(2 * np.linalg.norm(x[feet, :2], axis=1).max()) if len(feet) else 0.0,
        "opening_heights": heights,
        "min_opening_height": float(min(heights)) if heights else 0.0,
        "opening_widths": widths,
        "opening_clear_widths": clear,
        "min_opening_clear_width": float(min(clear)) if clear else 0.0,
        "overhang_diameter": float(2 * np.linalg.norm(skin[:, :2], axis=1).max()),
        "max_free_edge_sag": float(sags.max()) if sags.size else 0.0,
        "curvature_wale": float(np.mean(kw)) if kw else 0.0,
        "curvature_course": float(np.mean(kc)) if kc else 0.0,
        "apex_curvature_max": k1,
        "apex_curvature_min": k2,
        "max_strut_compression": float(max(0.0, -strut_f.min())) if strut_f.size else 0.0,
        "max_cable_tension": float(max(0.0, cable_f.max())) if cable_f.size else 0.0,
        "above_ground": bool(np.all(x[free, 2] >= 0.0)),
        "n_struts": int(n_struts),
        "n_feet": int(len(feet)),
        "membrane_area": float(area),
    }


ON_FLOOR = 1e-3
"""m: a free node this low rests on the floor."""


def shape_metrics(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel,
                  result: SolveResult) -> dict[str, Any]:
    """The form metrics of ``result`` on ``model`` (built on ``net``), with the membrane's size and, in the
    physical model, the largest knit tension per width."""
    edge_forces = model.edge_forces(net, result.nodes, result.forces)
    if model.n_anchors:  # the sockets' anchors are no part of the shell
        result = replace(result, nodes=result.nodes[:model.n_body])
    out = form_metrics(pattern, net, result, model.n_struts, design.hub_radius, design.head_height,
                       model.strut_forces(result.forces), edge_forces)
    out["membrane_nodes"] = net.n_nodes
    out["membrane_resolution"] = net.resolution
    free = ~model.network.fixed[:model.n_body].all(axis=1)
    floor = int(np.sum(free & (result.nodes[:, 2] <= ON_FLOOR)))
    out["on_floor"] = floor
    if floor and design.feet == "outer_row":
        out["above_ground"] = False  # a shell on its feet whose knit lies on the floor has come down
    extra = result.extra
    out["form_path"] = str(extra.get("path", "from the flat start lifted by upward_bias"))
    if "standing_load" in extra:
        out["standing_load"] = float(extra["standing_load"])
        out["snap_through_load"] = extra["snap_through_load"]
    if model.node_mass is not None and design.membrane_model == "physical":
        out["dead_load"] = GRAVITY * float(model.node_mass.sum())
    if model.dead is not None:
        out["dead_load_parts"] = model.dead.summary()
    if model.triangles:
        out["max_knit_tension"] = float(model.membrane_tension(result.nodes)[0][:, 0].max(initial=0.0))
    elif model.width is not None:
        out["max_knit_tension"] = knit_tension(result.forces[model.cables], model.width)
    return out
