"""Crossing struts split at their crossings, for the model with crossing contact.

Each strut gets a node at each of its crossings (at the flat crossing point, lifted like the ends);
member k runs from end 2k to its first crossing node, its further segments come after the cables;
a hinge of EI (with the sleeve's knock-down) bends it at each crossing node, and a contact per
crossing keeps the first-inserted strut on the membrane side of the second, at least
``design.contact_gap`` from it: up at the start (the membrane is knitted flat, the struts go in on
top of it, and the shell is then turned over: the membrane is outside, paper Sec. 4.3).

In the physical model the knit strip along each second strut passes over the first strut's crossing
node: the first strut lies on the membrane, the second touches it only at its ends (paper Sec. 4.3:
it "stretches the membrane into an arc dependent on the cross section of the first strut").
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.shell.design import Design
from core.shell.pattern import COURSE, StrutPattern, crossings
from core.types import FloatArray, FloatM, FloatNx3, IntArray

__all__ = ["Crossed", "Laps", "ModelArrays", "find_laps", "membrane_normals", "split_at_crossings"]


@dataclass(frozen=True, eq=False)
class ModelArrays:
    """A model's nodes and members as the builder assembles them."""

    nodes: FloatNx3
    lift: FloatNx3
    """The start's upward bias at each node, m."""
    edges: np.ndarray
    rest: FloatM
    ea: FloatM
    mass: FloatM | None
    """kg of each member, or None (no self-weight)."""
    index: np.ndarray | None = None
    """Physical model: each member's law terms (:mod:`core.engine.laws`)."""
    scale: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class Crossed:
    """The model's arrays with every crossing strut split at its crossings."""

    arrays: ModelArrays
    segment_strut: IntArray
    strip_of: IntArray
    """Physical model: the second strut of each crossing whose knit strip was split over the first
    (the second half of each is a cable after the old ones)."""
    engine: dict[str, Any]
    """The hinges and contacts, as :func:`core.engine.network.build_network` takes them (the crossings inside
    units: their sides are known at the flat start)."""
    lap_contacts: IntArray
    """(L, 6) the laps' contact rows (a0, a, a1, b0, b, b1), for :meth:`core.engine.Network.with_contacts` with
    their signs from the form."""
    model: dict[str, Any]
    """The crossing fields of :class:`core.shell.model.ShellModel`."""


def first_and_second(pattern: StrutPattern, design: Design, pairs: IntArray) -> list[tuple[int, int]]:
    """For each crossing, (the strut inserted first, the other): within a unit as the design's order
    says; between units the inner row's (units go in from the innermost row out, paper Sec. 4.3)."""
    out = []
    for i, j in pairs:
        first, second = int(i), int(j)
        if pattern.row[i] == pattern.row[j] and pattern.column[i] == pattern.column[j]:
            kind = design.first_kind(int(pattern.row[i]), int(pattern.column[i]))
            if pattern.kind[first] != (COURSE if kind == "course" else 1 - COURSE):
                first, second = second, first
        elif pattern.row[j] < pattern.row[i]:
            first, second = second, first
        out.append((first, second))
    return out


@dataclass
class _Nodes:
    """The crossing nodes: which node each strut has at each crossing, in order along each strut."""

    node_of: dict[tuple[int, int], int]
    chain: dict[int, list[tuple[float, int]]]
    points: FloatArray
    """(P, 2) the flat positions of the new nodes."""
    entries: FloatArray
    """(E, 3) rows (node, strut, place along it)."""


def _crossing_nodes(pairs: IntArray, where: FloatArray, ends: FloatArray, firsts: list[tuple[int, int]],
                    n0: int, on_membrane: IntArray | None) -> _Nodes:
    node_of: dict[tuple[int, int], int] = {}
    chain: dict[int, list[tuple[float, int]]] = {}
    new_points: list[FloatArray] = []
    entries: list[tuple[int, int, float]] = []
    for q, (i, j) in enumerate(pairs):
        for side, strut in enumerate((i, j)):
            if on_membrane is not None and q < len(on_membrane) and int(strut) == firsts[q][0]:
                node = int(on_membrane[q])  # the first strut lies on the knit: its crossing is a membrane node
            else:
                node = n0 + len(new_points)
                a, b = ends[2 * strut], ends[2 * strut + 1]
                new_points.append(a + where[q, side] * (b - a))  # the flat place of its node (a lap's differ)
            node_of[(int(strut), q)] = node
            entries.append((node, int(strut), float(where[q, side])))
            chain.setdefault(int(strut), []).append((float(where[q, side]), node))
    return _Nodes(node_of, chain, np.array(new_points, dtype=float).reshape(-1, 2),
                  np.array(entries, dtype=float).reshape(-1, 3))


_Segments = tuple[list[Any], list[float], list[float], list[float], list[int], list[Any]]


def _split_struts(chain: dict[int, list[tuple[float, int]]], length: FloatM, edges: np.ndarray, rest: FloatM,
                  ea: FloatM, mass: FloatM | None) -> _Segments:
    """Each strut's first segment in place (``edges``, ``rest``, ``mass`` updated); the further segments'
    (edges, rest lengths, EA, masses, owning struts) and the hinges at the crossing nodes returned."""
    out: _Segments = ([], [], [], [], [], [])
    for strut, stops in sorted(chain.items()):
        stops.sort()
        ts = [0.0] + [t for t, _ in stops] + [1.0]
        ids = [2 * strut] + [node for _, node in stops] + [2 * strut + 1]
        whole = None if mass is None else float(mass[strut])
        edges[strut] = (ids[0], ids[1])
        rest[strut] = length[strut] * ts[1]
        if mass is not None and whole is not None:
            mass[strut] = whole * ts[1]
        for k in range(1, len(ids) - 1):
            out[0].append((ids[k], ids[k + 1]))
            out[1].append(length[strut] * (ts[k + 1] - ts[k]))
            out[2].append(ea[strut])
            out[3].append(0.0 if whole is None else whole * (ts[k + 1] - ts[k]))
            out[4].append(strut)
            out[5].append((ids[k - 1], ids[k], ids[k + 1]))
    return out


_Wraps = tuple[list[Any], list[float], list[float], list[Any], list[Any], list[int]]


def _wrap_strips(firsts: list[tuple[int, int]], pairs: IntArray, where: FloatArray,
                 node_of: dict[tuple[int, int], int], strips: int | None, edges: np.ndarray, rest: FloatM,
                 ea: FloatM, index: np.ndarray | None, scale: np.ndarray | None) -> _Wraps:
    """The knit strip of each second strut split over the first strut's crossing node: its first
    half in place (``edges``, ``rest`` updated), the second half's arrays returned."""
    out: _Wraps = ([], [], [], [], [], [])
    if strips is None:
        return out
    assert index is not None and scale is not None
    for q, (first, second) in enumerate(firsts):
        k = strips + second
        over = node_of[(first, q)]
        at = float(where[q, 0] if pairs[q, 0] == second else where[q, 1])
        whole = float(rest[k])
        edges[k] = (2 * second, over)
        rest[k] = whole * at
        out[0].append((over, 2 * second + 1))
        out[1].append(whole * (1.0 - at))
        out[2].append(float(ea[k]))
        out[3].append(index[k])
        out[4].append(scale[k])
        out[5].append(second)
    return out


@dataclass(frozen=True, eq=False)
class Laps:
    """Struts of different units that pass each other in a form (a reciprocal pattern's struts reach past their
    neighbours' ends), found from its geometry (:func:`find_laps`)."""

    pairs: IntArray
    """(L, 2) the struts, the one on the membrane's side first."""
    where: FloatArray
    """(L, 2) the place of their closest approach along each, 0 at its end 2k and 1 at 2k + 1."""
    distance: FloatArray
    """(L,) their axes' distance there in the form, m (below the tubes' diameter: they pass through each other)."""
    sign: FloatArray
    """(L,) +-1: the first lies on the side ``sign (u x w)`` of the second (u, w: their directions, end 2k to
    2k + 1), as the form has them (:attr:`core.engine.Network.contact_sign`)."""


LAP_CAPTURE = 1.5
"""Struts whose axes pass within this many times the contact gap of each other in the form lap."""
LAP_END = 0.02
"""...at places along both at least this share of their lengths from their ends (at the end, a pocket)."""


def find_laps(ends: FloatArray, n_struts: int, gap: float, exclude: IntArray, sides: FloatArray) -> Laps:
    """The laps of the straight struts between the form's end nodes ``ends`` (2 S, 3): each pair of struts not in
    ``exclude`` (K, 2) whose axes come within :data:`LAP_CAPTURE` x ``gap`` of each other away from their ends.
    The strut nearer the membrane there (``sides`` (2 S, 3): the membrane's outward normal at each end; the knit
    lies on the struts) goes first."""
    a0, a1 = ends[0:2 * n_struts:2], ends[1:2 * n_struts:2]
    u = a1 - a0
    skip = {tuple(sorted(map(int, p))) for p in np.asarray(exclude).reshape(-1, 2)}
    pairs, where, dist, sign = [], [], [], []
    for i in range(n_struts):
        for j in range(i + 1, n_struts):
            if (i, j) in skip:
                continue
            s, t, d = _closest(a0[i], u[i], a0[j], u[j])
            if not (d < LAP_CAPTURE * gap and LAP_END < s < 1 - LAP_END and LAP_END < t < 1 - LAP_END):
                continue
            out = sides[2 * i] + s * (sides[2 * i + 1] - sides[2 * i]) + sides[2 * j] + t * (
                sides[2 * j + 1] - sides[2 * j])
            delta = (a0[i] + s * u[i]) - (a0[j] + t * u[j])
            first_i = float(delta @ out) >= 0.0  # the outer one: the knit lies on the struts
            a, b = (i, j) if first_i else (j, i)
            n = np.cross(u[a], u[b])
            apart = float(n @ (delta if first_i else -delta)) / float(np.linalg.norm(n))
            # as the form has them, or where they all but meet, the outer one outside
            side = apart if abs(apart) > 0.1 * gap else float(n @ out)
            pairs.append((a, b))
            where.append((s, t) if first_i else (t, s))
            dist.append(d)
            sign.append(1.0 if side > 0 else -1.0)
    return Laps(np.array(pairs, np.int64).reshape(-1, 2), np.array(where, float).reshape(-1, 2), np.array(dist),
                np.array(sign))


def membrane_normals(x: FloatArray, triangles: IntArray, flat: FloatArray, n: int) -> FloatArray:
    """(n, 3) the unit normal at each of the first ``n`` nodes of the membrane at ``x`` (area-weighted over its
    triangles), on the side that faced up when it was flat (``flat`` (N, 2)): the face the struts go in on."""
    a, b, c = (x[triangles[:, k]] for k in range(3))
    normal = np.cross(b - a, c - a)
    fa, fb, fc = (flat[triangles[:, k]] for k in range(3))
    up = np.sign((fb[:, 0] - fa[:, 0]) * (fc[:, 1] - fa[:, 1]) - (fb[:, 1] - fa[:, 1]) * (fc[:, 0] - fa[:, 0]))
    normal *= up[:, None]
    out = np.zeros((n, 3))
    for k in range(3):
        keep = triangles[:, k] < n
        np.add.at(out, triangles[keep, k], normal[keep])
    return out / np.maximum(np.linalg.norm(out, axis=1), 1e-300)[:, None]


def _closest(p: FloatArray, u: FloatArray, q: FloatArray, w: FloatArray) -> tuple[float, float, float]:
    """The places (0..1) along the segments p + s u and q + t w where they come closest, and the distance."""
    e = p - q
    a, b, c, d_, f = float(u @ u), float(u @ w), float(w @ w), float(u @ e), float(w @ e)
    den = a * c - b * b
    s = float(np.clip((b * f - c * d_) / den, 0.0, 1.0)) if den > 1e-14 * a * c else 0.0
    t = float(np.clip((f + s * b) / c, 0.0, 1.0))
    s = float(np.clip((t * b - d_) / a, 0.0, 1.0))
    return s, t, float(np.linalg.norm(e + s * u - t * w))


def split_at_crossings(pattern: StrutPattern, design: Design, arrays: ModelArrays, *, strips: int | None = None,
                       on_membrane: IntArray | None = None, laps: Laps | None = None) -> Crossed:
    """Split each strut of ``arrays`` at its crossings (see the module).

    ``strips`` (physical model: the member index of strut 0's knit strip): the strip along each
    second strut passes over the first strut's crossing node. ``on_membrane`` (a resolution level: the
    membrane node at each crossing, the struts' lines being mesh edges): the first strut's crossing
    node is that membrane node, so the knit under the second strut passes over the first strut there;
    only the second strut gets a node of its own."""
    pairs, where = crossings(pattern)
    radius = np.linalg.norm(pattern.ends, axis=1)
    firsts = first_and_second(pattern, design, pairs)
    n_cross = len(pairs)
    if laps is not None and len(laps.pairs):
        pairs, where = np.r_[pairs, laps.pairs], np.r_[where, laps.where]
        firsts += [(int(i), int(j)) for i, j in laps.pairs]
    found = _crossing_nodes(pairs, where, pattern.ends, firsts, len(arrays.nodes), on_membrane)
    placed = found.points
    extra = np.c_[placed, np.zeros(len(placed))]
    lift_extra = np.zeros_like(extra)
    lift_extra[:, 2] = design.upward_bias * np.clip(1.0 - (np.linalg.norm(placed, axis=1) / float(radius.max())) ** 2,
                                                    0.0, None)
    edges, rest, ea = arrays.edges.copy(), arrays.rest.copy(), arrays.ea.copy()
    mass = None if arrays.mass is None else arrays.mass.copy()
    seg_edges, seg_rest, seg_ea, seg_mass, owner, hinges = _split_struts(found.chain, pattern.physical_length,
                                                                         edges, rest, ea, mass)
    contacts = [(2 * a, found.node_of[(a, q)], 2 * a + 1, 2 * b, found.node_of[(b, q)], 2 * b + 1)
                for q, (a, b) in enumerate(firsts)]
    wrap_edges, wrap_rest, wrap_ea, wrap_index, wrap_scale, wrapped = _wrap_strips(
        firsts, pairs, where, found.node_of, strips, edges, rest, ea, arrays.index, arrays.scale)
    w, e = len(wrap_edges), len(seg_edges)
    section = design.strut_section
    engine: dict[str, Any] = dict(
        hinges=hinges, hinge_ei=section.ei * section.sleeve_knockdown,
        contacts=contacts[:n_cross], contact_gap=design.contact_gap, contact_side=(0.0, 0.0, 1.0))
    index, scale = arrays.index, arrays.scale
    split = replace(
        arrays, nodes=np.r_[arrays.nodes, extra], lift=np.r_[arrays.lift, lift_extra],
        edges=np.vstack([edges, np.array(wrap_edges, dtype=np.int64).reshape(-1, 2),
                         np.array(seg_edges, dtype=np.int64).reshape(-1, 2)]),
        rest=np.r_[rest, wrap_rest, seg_rest], ea=np.r_[ea, wrap_ea, seg_ea],
        mass=None if mass is None else np.r_[mass, np.zeros(w), seg_mass],
        index=None if index is None else np.r_[index, np.array(wrap_index).reshape(-1, 2), np.full((e, 2), -1)],
        scale=None if scale is None else np.r_[scale, np.array(wrap_scale).reshape(-1, 2), np.zeros((e, 2))])
    table = found.entries
    return Crossed(
        arrays=split, segment_strut=np.array(owner, dtype=np.int64), strip_of=np.array(wrapped, dtype=np.int64),
        engine=engine, lap_contacts=np.array(contacts[n_cross:], dtype=np.int64).reshape(-1, 6),
        model=dict(segment_strut=np.array(owner, dtype=np.int64),
                   contact_struts=np.array(firsts, dtype=np.int64).reshape(-1, 2),
                   crossing_node=table[:, 0].astype(np.int64), crossing_strut=table[:, 1].astype(np.int64),
                   crossing_at=table[:, 2]))
