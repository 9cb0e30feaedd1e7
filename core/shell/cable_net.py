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

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.spatial import Delaunay

from core.shell.design import Design
from core.shell.pattern import StrutPattern, crossings, inside_convex
from core.types import FloatArray, IntArray

__all__ = ["CableNet", "cable_net", "inside_membrane", "locate", "membrane_boundary", "membrane_polygons",
           "resolution_ladder"]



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
    """(T, 3) membrane triangles: Delaunay triangles whose edges are all cables or struts (level 0), or the
    quality mesh's triangles (a resolution level)."""
    nodes: FloatArray
    """(M, 2) flat positions of the membrane's nodes, m: the strut ends first (node i < 2S is end i), then
    at a resolution level the mesh's further nodes."""
    resolution: float | None = None
    """The target edge length of the quality mesh, m; None: level 0, the net on the strut ends alone."""
    node_axis: FloatArray | None = None
    """(M, 2) each node's wale-wise unit axis: its petal's, the mean of two petals' on a hub wedge."""
    crossing_nodes: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """A resolution level with crossing contact: the membrane node at each crossing of
    :func:`core.shell.pattern.crossings` (in its order), where the strut inserted first lies on the knit;
    the struts' flat lines are mesh edges. Empty otherwise."""

    @property
    def n_nodes(self) -> int:
        return int(len(self.nodes))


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
    if n_petals == 2:  # petals 0 and 1 meet on both sides of the hub: only the side after petal 0
        centroid = pts[tri].mean(axis=1)
        wedge &= np.arctan2(centroid[:, 1], centroid[:, 0]) >= 0.0
    # triangles joining three petals (the very centre) are dropped: they would cross a gap
    base = tri[own | wedge]
    out = []
    for p in range(n_petals):
        moved = (base // per + p) % n_petals * per + base % per
        out.append(moved)
    return np.vstack(out)


def cable_net(pattern: StrutPattern, design: Design, *, resolution: float | None | Literal["design"] = "design"
              ) -> CableNet:
    """The cable net at ``resolution``: "design" for the design's ``membrane_resolution``, None for
    level 0, or a target edge length in m. Level 0 is the restricted Delaunay net on the strut ends; a
    resolution level meshes the same membrane with a quality triangulation of that edge length (see
    :func:`refined`)."""
    h = design.membrane_resolution if resolution == "design" else resolution
    coarse = _level0(pattern, design)
    return coarse if h is None else refined(pattern, design, coarse, h)


def _level0(pattern: StrutPattern, design: Design) -> CableNet:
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
    return CableNet(edges=e, rest_length=length, ea=ea, wale_angle=phi, triangles=tri[whole], nodes=pts,
                    node_axis=pattern.axes[pattern.end_petal])


MIN_ANGLE = 30.0
"""Triangle's quality bound, degrees: no mesh angle below it away from the boundary's corners."""


def refined(pattern: StrutPattern, design: Design, coarse: CableNet, h: float) -> CableNet:
    """The membrane of level 0 (the union of its triangles) meshed with interior nodes: a constrained
    quality Delaunay triangulation (Shewchuk's Triangle, angles of at least MIN_ANGLE, areas of at
    most an equilateral triangle of side ``h``) with every strut end a vertex and the boundary of
    level 0's membrane, split into equal pieces no longer than ``h``, as its boundary; so a finer level
    is the same membrane (the same outline, openings and gaps) more finely divided, never across a
    gap. One petal and the hub wedge after it are meshed and rotated onto the others, so the mesh,
    like level 0's, has the pattern's n-fold symmetry; nodes on the wedges' edges are shared.

    Each cable's wale-wise axis is the mean of its two nodes' axes: a petal's own axis inside it, the
    mean of the two petals' on the hub wedge between them (level 0's rule for the strut ends)."""
    sector, region = _sector(pattern, coarse)
    # the struts' lines are mesh edges with crossing contact (the crossings are nodes). Not for the triangle
    # membrane, whose triangles carry the knit along a strut wherever its line runs: as edges they put a
    # strut end within millimetres of a neighbour's line (the reciprocal pattern's point) and the quality
    # mesh then has about 2,500 nodes at every level from 0.4 m to 0.2 m (354 to 561 without)
    lines = _strut_lines(pattern) if design.crossing_contact else []
    verts, xy, faces, face_region = _mesh_sector(pattern.ends, sector, region, h, lines)
    nodes, axis_all, faces_all = _rotate_merge(pattern, verts, xy, faces, face_region)
    at = np.zeros(0, np.int64)
    if design.crossing_contact:
        from scipy.spatial import cKDTree

        pairs, where = crossings(pattern)
        start = pattern.ends[2 * pairs[:, 0]]
        points = start + where[:, :1] * (pattern.ends[2 * pairs[:, 0] + 1] - start)
        dist, at = cKDTree(nodes).query(points)
        if len(points) and float(dist.max()) > 1e-6 * h:
            raise ValueError(f"a crossing at {points[int(np.argmax(dist))]} is no mesh node")
    n_ends = len(pattern.ends)
    e = np.sort(np.vstack([faces_all[:, [0, 1]], faces_all[:, [1, 2]], faces_all[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    e = e[~((e[:, 1] < n_ends) & (e[:, 0] % 2 == 0) & (e[:, 1] == e[:, 0] + 1))]  # the struts' own edges
    vec = nodes[e[:, 1]] - nodes[e[:, 0]]
    length = np.linalg.norm(vec, axis=1)
    axis = axis_all[e[:, 0]] + axis_all[e[:, 1]]
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    phi = np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", vec, axis)) / length, 0.0, 1.0))
    ea = design.cable_ea * (np.cos(phi) ** 2 + np.sin(phi) ** 2 / design.anisotropy)
    return CableNet(edges=e, rest_length=length, ea=ea, wale_angle=phi, triangles=faces_all, nodes=nodes,
                    resolution=h, crossing_nodes=np.asarray(at, np.int64),
                    node_axis=axis_all / np.linalg.norm(axis_all, axis=1)[:, None])



def _strut_lines(pattern: StrutPattern) -> list[FloatArray]:
    """Petal 0's struts as flat polylines from end to end through their crossings (the points where
    crossing struts meet are the same points in both lines)."""
    pairs, where = crossings(pattern)
    stops: dict[int, list[float]] = {}
    for (i, j), (s, t) in zip(pairs, where, strict=True):
        stops.setdefault(int(i), []).append(float(s))
        stops.setdefault(int(j), []).append(float(t))
    ends = pattern.ends
    out = []
    for k in np.flatnonzero(pattern.petal == 0):
        a, b = ends[2 * k], ends[2 * k + 1]
        ts = sorted(stops.get(int(k), []))
        out.append(np.vstack([a, *(a + t * (b - a) for t in ts), b]))
    return out


def _sector(pattern: StrutPattern, coarse: CableNet) -> tuple[IntArray, IntArray]:
    """Level 0's triangles of petal 0 (region 0) and of the hub wedge after it (region 1)."""
    ends = pattern.ends
    n_petals = len(pattern.axes)
    tri = np.unique(np.sort(coarse.triangles, axis=1), axis=0)
    petal = pattern.end_petal[tri]
    span = np.sort(petal, axis=1)
    centroid = ends[tri].mean(axis=1)
    angle = np.mod(np.arctan2(centroid[:, 1], centroid[:, 0]), 2 * np.pi)  # petal 0's axis is at angle 0
    own = (petal == 0).all(axis=1)
    wedge = ~own & np.isin(petal, [0, 1]).all(axis=1) & (span[:, 0] == 0) & (span[:, 2] == 1) \
        & (angle < 2 * np.pi / n_petals)
    region = np.r_[np.zeros(int(own.sum()), np.int64), np.ones(int(wedge.sum()), np.int64)]
    return np.r_[tri[own], tri[wedge]], region


def _mesh_sector(ends: FloatArray, sector: IntArray, region: IntArray, h: float,
                 lines: list[FloatArray] | None = None) -> tuple[IntArray, FloatArray, IntArray, IntArray]:
    """(the sector's strut ends, the mesh's vertices (those ends first), its triangles, each triangle's
    region): Triangle on the sector's ends with its boundary split into pieces of at most ``h``
    (``Y``: no further points on it, so neighbouring sectors' boundary nodes coincide); triangles
    outside the sector (in a concave notch or a hole) are dropped. ``lines``: polylines inside the
    sector (from strut end to strut end) that become mesh edges, split likewise."""
    import triangle as tr

    pairs = np.sort(np.vstack([sector[:, [0, 1]], sector[:, [1, 2]], sector[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(pairs, axis=0, return_counts=True)
    verts = np.unique(sector)
    local = {int(v): k for k, v in enumerate(verts)}
    points = [ends[verts]]
    segments = []
    n_in = len(verts)
    for a, b in uniq[count == 1]:
        pa, pb = ends[a], ends[b]
        m = max(1, int(math.ceil(float(np.linalg.norm(pb - pa)) / h - 1e-9)))
        ids = [local[int(a)], *range(n_in, n_in + m - 1), local[int(b)]]
        n_in += m - 1
        points.append(pa + np.outer(np.arange(1, m) / m, pb - pa))
        segments += list(zip(ids[:-1], ids[1:], strict=True))
    pool = np.vstack(points)
    for line in lines or []:
        ids = []
        for q in line:
            hit = np.flatnonzero(np.linalg.norm(pool - q, axis=1) <= 1e-9 * h)
            if len(hit):
                ids.append(int(hit[0]))
            else:
                ids.append(n_in)
                pool = np.vstack([pool, q])
                n_in += 1
        for a, b in zip(ids[:-1], ids[1:], strict=True):
            pa, pb = pool[a], pool[b]
            m = max(1, int(math.ceil(float(np.linalg.norm(pb - pa)) / h - 1e-9)))
            inner = list(range(n_in, n_in + m - 1))
            pool = np.vstack([pool, pa + np.outer(np.arange(1, m) / m, pb - pa)])
            n_in += m - 1
            chain = [a, *inner, b]
            segments += list(zip(chain[:-1], chain[1:], strict=True))
    points = [pool]
    area = math.sqrt(3.0) / 4.0 * h * h
    mesh = tr.triangulate({"vertices": np.vstack(points), "segments": np.array(segments)},
                          f"pq{MIN_ANGLE:g}a{area:.15f}YQ")  # fixed point: Triangle reads an "e" as a switch
    xy, faces = np.asarray(mesh["vertices"], float), np.asarray(mesh["triangles"], np.int64)
    home = locate(xy[faces].mean(axis=1), ends, sector)
    return verts, xy, faces[home >= 0], region[home[home >= 0]]


def _rotate_merge(pattern: StrutPattern, verts: IntArray, xy: FloatArray, faces: IntArray,
                  face_region: IntArray) -> tuple[FloatArray, FloatArray, IntArray]:
    """The sector's mesh rotated onto every petal: (nodes, each node's wale-wise axis, triangles), the
    strut ends first in their own numbering; mesh nodes that land on one another merge."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    ends, axes = pattern.ends, pattern.axes
    n_petals, n_ends = len(axes), len(ends)
    per = n_ends // n_petals
    new = np.arange(len(verts), len(xy))
    node_axis = np.zeros((len(xy), 2))
    for k in range(3):
        node_axis[faces[:, k]] = np.where(face_region[:, None] == 0, axes[0], axes[0] + axes[1 % n_petals])
    extra_xy, extra_axis, sector_faces = [], [], []
    for p in range(n_petals):
        c, s = math.cos(2 * math.pi * p / n_petals), math.sin(2 * math.pi * p / n_petals)
        rot = np.array([[c, -s], [s, c]])
        gid = np.empty(len(xy), np.int64)
        gid[:len(verts)] = (verts // per + p) % n_petals * per + verts % per
        gid[len(verts):] = n_ends + p * len(new) + np.arange(len(new))
        extra_xy.append(xy[new] @ rot.T)
        extra_axis.append(node_axis[new] @ rot.T)
        sector_faces.append(gid[faces])
    extra = np.vstack(extra_xy)
    scale = float(np.ptp(ends, axis=0).max()) or 1.0
    close = cKDTree(extra).query_pairs(1e-7 * scale, output_type="ndarray")
    link = coo_matrix((np.ones(len(close)), (close[:, 0], close[:, 1])), shape=(len(extra), len(extra)))
    _, label = connected_components(link, directed=False)
    first = np.full(label.max(initial=-1) + 1, -1, np.int64)
    for i in range(len(extra) - 1, -1, -1):
        first[label[i]] = i
    keep = np.flatnonzero(first[label] == np.arange(len(extra)))  # the first of each merged group
    renumber = np.empty(len(extra), np.int64)
    renumber[keep] = np.arange(len(keep))
    renumber = renumber[first[label]]
    faces_all = np.vstack(sector_faces)
    faces_all = np.where(faces_all >= n_ends, n_ends + renumber[np.clip(faces_all - n_ends, 0, None)], faces_all)
    nodes = np.vstack([ends, extra[keep]])
    axis_all = np.vstack([axes[pattern.end_petal], np.vstack(extra_axis)[keep]])
    axis_all /= np.linalg.norm(axis_all, axis=1)[:, None]
    return nodes, axis_all, faces_all


def locate(points: FloatArray, xy: FloatArray, triangles: IntArray) -> IntArray:
    """The triangle (of ``triangles`` on the flat nodes ``xy``) holding each point: matplotlib's
    trapezoid-map point location; a point it finds on no triangle (round-off on a boundary edge) takes the
    triangle it is least outside of, when that is within round-off; else -1."""
    from matplotlib.tri import Triangulation

    found = np.asarray(Triangulation(xy[:, 0], xy[:, 1], triangles).get_trifinder()(points[:, 0], points[:, 1]),
                       np.int64)
    lost = np.flatnonzero(found < 0)
    a, b, c = (xy[triangles[:, k]][None] for k in range(3))
    for start in range(0, len(lost), 64):  # few: the points on boundary edges the trapezoid map missed
        ids = lost[start:start + 64]
        worst = np.min(_barycentric(points[ids, None, :], a, b, c), axis=2)
        best = np.argmax(worst, axis=1)
        found[ids] = np.where(worst[np.arange(len(ids)), best] >= -1e-9, best, -1)
    return found


def barycentric(points: FloatArray, xy: FloatArray, triangles: IntArray, which: IntArray) -> FloatArray:
    """(P, 3) barycentric coordinates of each point in its triangle ``which``."""
    t = triangles[which]
    return _barycentric(points, xy[t[:, 0]], xy[t[:, 1]], xy[t[:, 2]])


def _barycentric(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[..., 0] * v1[..., 1] - v1[..., 0] * v0[..., 1]
    den = np.where(den == 0, 1e-300, den)
    l1 = (v2[..., 0] * v1[..., 1] - v1[..., 0] * v2[..., 1]) / den
    l2 = (v0[..., 0] * v2[..., 1] - v2[..., 0] * v0[..., 1]) / den
    return np.stack([1.0 - l1 - l2, l1, l2], axis=-1)


def resolution_ladder(h: float, coarse: CableNet) -> list[float]:
    """The target edge lengths a solve at ``h`` passes through, coarsest first: ``h`` doubled while the
    level stays finer than level 0's cables (their median length), then ``h``."""
    median = float(np.median(coarse.rest_length)) if len(coarse.rest_length) else h
    out = [h]
    while 2 * out[-1] < 0.5 * median:
        out.append(2 * out[-1])
    return out[::-1]
