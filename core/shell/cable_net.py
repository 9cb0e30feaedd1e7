"""The cable net, a Delaunay mesh on the strut ends restricted to the membrane (Fig. 2c).

The membrane is the union of the petal outlines and the hub polygon their hub edges enclose.
A Delaunay edge becomes a cable only if it lies inside the membrane: both ends inside, and no
proper crossing with the membrane's boundary (petal sides and tips, and the mouths of the gaps
between neighbouring petals at the hub), tested exactly segment against segment. Edges a strut
already spans are dropped too. Rest lengths are the flat distances; stiffness follows
orientation: ``EA(phi) = cable_ea (cos^2 phi + sin^2 phi / anisotropy)`` with phi the angle to
the wale-wise axis of the petal (the mean of both petals' axes for a cable across the hub);
knit is stiffer wale-wise (paper Sec. 2.1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

from core.shell.design import Design
from core.shell.pattern import StrutPattern, inside_convex
from core.types import FloatArray, IntArray

__all__ = ["CableNet", "cable_net", "inside_membrane", "membrane_boundary", "membrane_polygons"]



@dataclass(frozen=True, eq=False)
class CableNet:
    edges: IntArray
    """(C, 2) strut-end indices."""
    rest_length: FloatArray
    """(C,) flat lengths, m."""
    ea: FloatArray
    """(C,) axial stiffness, N."""
    wale_angle: FloatArray
    """(C,) angle to the wale-wise axis (the mean axis of its ends' petals), radians in [0, pi/2]."""
    triangles: IntArray
    """(T, 3) membrane triangles: Delaunay triangles whose edges are all cables or struts."""


def membrane_polygons(pattern: StrutPattern) -> list[FloatArray]:
    """Convex polygons whose union is the flat membrane: each petal, and the hub."""
    polys = [o for o in pattern.outlines]
    hub = np.array([[o[3], o[0]] for o in pattern.outlines]).reshape(-1, 2)
    if len(hub) >= 3:
        centre = hub.mean(axis=0)
        order = np.argsort(np.arctan2(hub[:, 1] - centre[1], hub[:, 0] - centre[0]))
        polys.append(hub[order])
    return polys


def inside_membrane(points: FloatArray, pattern: StrutPattern, tol: float = 1e-9) -> np.ndarray:
    """True for flat points inside (or on the edge of) the membrane."""
    inside = np.zeros(len(points), dtype=bool)
    for poly in membrane_polygons(pattern):
        inside |= inside_convex(points, poly, tol)
    return inside


def membrane_boundary(pattern: StrutPattern) -> FloatArray:
    """(B, 2, 2) boundary segments of the flat membrane: petal sides, tips and the gap mouths."""
    segs = []
    outlines = pattern.outlines
    n = len(outlines)
    for k, o in enumerate(outlines):
        segs += [(o[0], o[1]), (o[1], o[2]), (o[2], o[3])]
        nxt = outlines[(k + 1) % n]
        if n > 1 and np.linalg.norm(o[3] - nxt[0]) > 1e-12:
            segs.append((o[3], nxt[0]))
    return np.array(segs)


def _crosses_boundary(a: FloatArray, b: FloatArray, pattern: StrutPattern) -> np.ndarray:
    """True where segment a-b properly crosses a boundary segment."""
    bound = membrane_boundary(pattern)
    c, d = bound[None, :, 0, :], bound[None, :, 1, :]
    a, b = a[:, None, :], b[:, None, :]

    def orient(p, q, r):  # type: ignore[no-untyped-def]
        return (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1]) - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])

    o1, o2 = orient(a, b, c), orient(a, b, d)
    o3, o4 = orient(c, d, a), orient(c, d, b)
    eps = 1e-12
    return np.any((o1 * o2 < -eps) & (o3 * o4 < -eps), axis=1)


def _symmetric_delaunay(pattern: StrutPattern) -> np.ndarray:
    """Delaunay triangles with the pattern's n-fold symmetry.

    Symmetric point sets have co-circular points where Delaunay picks a diagonal arbitrarily,
    which would break the symmetry of the form. So the triangles of petal 0 and of the hub wedge
    between petals 0 and 1 are taken from the triangulation and rotated onto the other petals.
    """
    pts = pattern.ends
    n_petals = len(pattern.axes)
    per = len(pts) // n_petals
    tri = Delaunay(pts).simplices
    petal = tri // per
    if n_petals == 1:
        return tri
    own = np.all(petal == 0, axis=1)
    span = np.sort(petal, axis=1)
    # triangles touching petals 0 and 1 only (both present), in the wedge after petal 0
    wedge = np.isin(petal, [0, 1]).all(axis=1) & (span[:, 0] == 0) & (span[:, 2] == 1)
    # triangles joining three petals (the very centre) are dropped: they would cross a gap
    base = tri[own | wedge]
    out = []
    for p in range(n_petals):
        moved = (base // per + p) % n_petals * per + base % per
        out.append(moved)
    return np.vstack(out)


def cable_net(pattern: StrutPattern, design: Design) -> CableNet:
    """The restricted Delaunay cable net on the strut ends."""
    pts = pattern.ends
    n = len(pts)
    tri = _symmetric_delaunay(pattern)
    tri_sorted = np.sort(tri, axis=1)
    keys = np.c_[tri_sorted[:, 0] * n + tri_sorted[:, 1], tri_sorted[:, 1] * n + tri_sorted[:, 2],
                 tri_sorted[:, 0] * n + tri_sorted[:, 2]]
    uniq = np.unique(keys)
    e = np.c_[uniq // n, uniq % n]
    e = e[~((e[:, 0] % 2 == 0) & (e[:, 1] == e[:, 0] + 1))]  # strut k joins ends 2k and 2k + 1
    ok = inside_membrane(pts, pattern)[e].all(axis=1) & ~_crosses_boundary(pts[e[:, 0]], pts[e[:, 1]], pattern)
    e = e[ok]
    vec = pts[e[:, 1]] - pts[e[:, 0]]
    length = np.linalg.norm(vec, axis=1)
    # the mean axis of the two ends' petals: a cable across the hub is judged by both, which keeps
    # the stiffness independent of the numbering (and the form n-fold symmetric)
    axis = pattern.axes[pattern.end_petal[e[:, 0]]] + pattern.axes[pattern.end_petal[e[:, 1]]]
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    cos = np.abs(np.einsum("ij,ij->i", vec, axis)) / length
    phi = np.arccos(np.clip(cos, 0.0, 1.0))
    ea = design.cable_ea * (np.cos(phi) ** 2 + np.sin(phi) ** 2 / design.anisotropy)
    kept = np.concatenate([e[:, 0] * n + e[:, 1], np.arange(0, n, 2) * n + np.arange(1, n, 2)])
    whole = np.isin(keys, kept).all(axis=1)
    return CableNet(edges=e, rest_length=length, ea=ea, wale_angle=phi, triangles=tri[whole])
