"""The shell network, struts and cables with feet on the ground, ready to form-find.

Struts get their physical length as rest length (they push the flat membrane open: the drawn
pocket distance is length / stretch); cables keep their flat lengths; the feet are pinned on the
ground at their flat positions times ``footprint_contraction`` (or on the circle of
``footprint_radius``); the ground is a one-sided
contact; the start is the flat pattern lifted by a dome-shaped ``upward_bias``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.engine.laws import make_laws
from core.engine.network import Network, build_network
from core.shell.cable_net import CableNet
from core.shell.design import Design
from core.shell.pattern import COURSE, StrutPattern, crossings
from core.types import GRAVITY, FloatArray, FloatM, FloatNx3, IntArray

__all__ = ["ShellModel", "edge_index", "shell_network", "triangle_areas", "tributary_widths"]


@dataclass(frozen=True, eq=False)
class ShellModel:
    network: Network
    perturbation: FloatNx3
    n_struts: int
    """Members 0..n_struts-1 are struts (strut k joins ends 2k, 2k+1, or with crossing contact end 2k to
    its first crossing node); then the cables: first the cable net's edges, then (physical model) one
    knit strip along each strut; then (crossing contact) the struts' further segments."""
    n_cables: int = -1
    """Cable members, after the struts and the pocket ties (-1: all the rest)."""
    n_ties: int = 0
    """Pocket ties, the members right after the struts: at a resolution level fine enough to put membrane
    nodes inside a pocket, each such node is tied to its strut end (see :func:`pocket_ties`)."""
    segment_strut: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Crossing contact: the strut of each member after the cables (its further segments)."""
    contact_struts: IntArray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    """(C, 2) the first-inserted and the second strut of each contact (network.contacts, same order)."""
    crossing_node: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """Crossing contact: each strut's node at each of its crossings (a node after the membrane's, or at
    a resolution level the first strut's membrane node there)..."""
    crossing_strut: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """...the strut it is on..."""
    crossing_at: FloatArray = field(default_factory=lambda: np.zeros(0))
    """...and where along it the node lies, 0 at end 2k, 1 at end 2k + 1."""

    def crossing_start(self, ends: FloatNx3) -> FloatNx3:
        """A start for the crossing model from a form of the struts as straight axial members (the
        strut-end nodes ``ends``): each crossing node on its strut's line; where the two struts of a
        contact pass through each other there (the first strut not on its side by the least gap),
        both crossing nodes moved apart along their common normal until it is."""
        n_ends = len(ends)  # the membrane's nodes (the model without crossings)
        x = np.array(self.network.nodes, dtype=float)
        x[:n_ends] = ends[:n_ends]
        k = self.crossing_strut
        a, b = x[2 * k], x[2 * k + 1]
        x[self.crossing_node] = a + self.crossing_at[:, None] * (b - a)
        net = self.network
        if len(net.contacts):
            c = net.contacts
            n = np.cross(x[c[:, 2]] - x[c[:, 0]], x[c[:, 5]] - x[c[:, 3]])
            n /= np.linalg.norm(n, axis=1)[:, None]
            apart = net.contact_sign * np.einsum("ij,ij->i", n, x[c[:, 1]] - x[c[:, 4]])
            overlap = np.maximum(net.contact_gap - apart, 0.0)
            shift = (0.5 * overlap * net.contact_sign)[:, None] * n
            x[c[:, 1]] += shift
            x[c[:, 4]] -= shift
        return x
    width: FloatM | None = None
    """Physical model: tributary width (m) of every cable member (the knit strip it stands for)."""
    wale_angle: FloatM | None = None
    """Physical model: every cable member's angle to the wale-wise axis, radians in [0, pi/2]."""
    node_mass: FloatM | None = None
    """kg at each node (struts, membrane, sleeves): always in the physical model, in the linear one
    when self-weight is on."""

    @property
    def cables(self) -> slice:
        """The cable members."""
        s = self.n_struts + self.n_ties
        return slice(s, self.network.n_members if self.n_cables < 0 else s + self.n_cables)

    def strut_forces(self, forces: FloatM) -> FloatM:
        """(S,) each strut's axial force, N: its most compressed segment's."""
        out = np.array(forces[:self.n_struts], dtype=float)
        if len(self.segment_strut):
            np.minimum.at(out, self.segment_strut, forces[self.cables.stop:])
        return out

    def drawn_members(self, forces: FloatM) -> tuple[np.ndarray, FloatM, FloatM]:
        """(edges, forces, rest lengths) of the struts end to end and the cables: the members as a
        drawing or a stored form lists them (a strut's segments as one)."""
        s = self.n_struts
        net = self.network
        struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
        rest = net.rest_length[:s].copy()
        if len(self.segment_strut):
            np.add.at(rest, self.segment_strut, net.rest_length[self.cables.stop:])
        edges = np.vstack([struts, net.edges[self.cables]])
        return edges, np.r_[self.strut_forces(forces), forces[self.cables]], np.r_[rest, net.rest_length[self.cables]]


def shell_network(pattern: StrutPattern, net: CableNet, design: Design) -> ShellModel:
    n_ends = net.n_nodes  # the membrane's nodes: the strut ends, then a resolution level's further nodes
    nodes = np.c_[net.nodes, np.zeros(n_ends)]
    fixed = np.zeros((n_ends, 3), dtype=bool)
    fixed[pattern.feet] = True
    if design.footprint_radius is not None:
        flat = np.linalg.norm(nodes[pattern.feet, :2], axis=1)
        nodes[pattern.feet, :2] *= (design.footprint_radius / flat)[:, None]
    else:
        nodes[pattern.feet, :2] *= design.footprint_contraction
    radius = np.linalg.norm(net.nodes, axis=1)
    lift = np.zeros((n_ends, 3))
    lift[:, 2] = design.upward_bias * np.clip(1.0 - (radius / float(radius.max())) ** 2, 0.0, None)
    if design.membrane_model == "physical":
        return _physical(pattern, net, design, nodes, fixed, lift)
    s = pattern.n_struts
    struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
    edges = np.vstack([struts, net.edges])
    rest = np.r_[pattern.physical_length, net.rest_length]
    ea = np.r_[np.full(s, design.strut_ea), net.ea]
    cable = np.r_[np.zeros(s, bool), np.ones(len(net.edges), bool)]
    mass = None
    node_mass = None
    if design.weighted:
        section = design.strut_section
        per_length = design.strut_mass_per_length
        strut_mass = (section.mass_per_length * pattern.physical_length + section.sleeve_mass
                      if per_length is None else per_length * pattern.physical_length)
        mass = np.r_[strut_mass, np.zeros(len(net.edges))]
        areal = design.knit.areal_mass if design.membrane_mass_per_area is None else design.membrane_mass_per_area
        # membrane weight: each triangle's flat area shared by its three corners
        node_mass = _corner_shares(net.nodes, net.triangles, n_ends) * areal
    cross = _crossed(pattern, design, nodes, lift, edges, rest, ea, mass, None, None,
                     on_membrane=net.crossing_nodes) if design.crossing_contact else None
    if cross is not None:
        nodes, lift, edges, rest, ea, mass = cross.nodes, cross.lift, cross.edges, cross.rest, cross.ea, cross.mass
        cable = np.r_[cable, np.zeros(len(cross.segment_strut), bool)]
        fixed = np.r_[fixed, np.zeros((len(nodes) - n_ends, 3), bool)]
        if node_mass is not None:
            node_mass = np.r_[node_mass, np.zeros(len(nodes) - n_ends)]
    network = build_network(nodes=nodes, edges=edges, is_cable=cable, rest_length=rest, ea=ea, fixed=fixed,
                            member_mass=mass, ground=design.feet != "none", **(cross.engine if cross else {}))
    if node_mass is not None:
        loads = network.loads.copy()
        loads[:, 2] -= GRAVITY * node_mass
        network = network.with_loads(loads)
        node_mass = node_mass + _end_shares(mass, edges, len(nodes))
    return ShellModel(network=network, perturbation=lift, n_struts=s, node_mass=node_mass,
                      n_cables=len(net.edges), **(cross.model if cross else {}))


def _physical(pattern: StrutPattern, net: CableNet, design: Design, nodes: FloatNx3, fixed: np.ndarray,
              lift: FloatNx3) -> ShellModel:
    """Struts of the real section; every membrane edge a knit strip of its tributary width carrying
    the knit's tension per width (wale- and course-wise curves blended by the edge's direction);
    one strip along each strut, stretched by it; self-weight from the materials."""
    n_ends = net.n_nodes  # the membrane's nodes
    s = pattern.n_struts
    section = design.strut_section
    struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
    all_edges = np.vstack([struts, net.edges])
    width_all = tributary_widths(net.nodes, all_edges, net.triangles)
    # the strip along a strut: the pocket-to-pocket fabric, drawn at length / stretch
    flat_strut = np.linalg.norm(pattern.ends[struts[:, 1]] - pattern.ends[struts[:, 0]], axis=1)
    strut_axis = pattern.axes[pattern.end_petal[struts[:, 0]]]
    cos = np.abs(np.einsum("ij,ij->i", pattern.ends[struts[:, 1]] - pattern.ends[struts[:, 0]], strut_axis))
    strut_phi = np.arccos(np.clip(cos / flat_strut, 0.0, 1.0))
    width = np.r_[width_all[s:], width_all[:s]]
    phi = np.r_[net.wale_angle, strut_phi]
    cable_edges = np.vstack([net.edges, struts])
    cable_rest = np.r_[net.rest_length, flat_strut]
    c = len(cable_edges)
    ties = pocket_ties(pattern, net, design)
    t = len(ties)
    tie_rest = np.linalg.norm(net.nodes[ties[:, 1]] - net.nodes[ties[:, 0]], axis=1)
    edges = np.vstack([struts, ties, cable_edges])
    rest = np.r_[pattern.physical_length, tie_rest, cable_rest]
    cable = np.r_[np.zeros(s + t, bool), np.ones(c, bool)]
    knit = design.knit
    index = np.r_[np.full((s + t, 2), -1), np.tile([0, 1], (c, 1))]
    scale = np.r_[np.zeros((s + t, 2)), np.c_[width * np.cos(phi) ** 2, width * np.sin(phi) ** 2]]
    nominal = width * knit.wale.tangent(1.0)  # a knit strip's tangent at 100 % strain: the force floor
    ea = np.r_[np.full(s + t, section.ea), np.maximum(nominal, 1e-9)]
    strut_mass = np.r_[section.mass_per_length * pattern.physical_length + section.sleeve_mass, np.zeros(t + c)]
    cross = _crossed(pattern, design, nodes, lift, edges, rest, ea, strut_mass, index, scale,
                     strips=s + t + len(net.edges), on_membrane=net.crossing_nodes) if design.crossing_contact else None
    n = n_ends
    if cross is not None:
        nodes, lift, edges, rest, ea = cross.nodes, cross.lift, cross.edges, cross.rest, cross.ea
        strut_mass = cross.mass
        index, scale = cross.index, cross.scale
        wraps = cross.strip_of
        width, phi = np.r_[width, width[len(net.edges) + wraps]], np.r_[phi, phi[len(net.edges) + wraps]]
        cable = np.r_[cable, np.ones(len(wraps), bool), np.zeros(len(cross.segment_strut), bool)]
        c += len(wraps)
        n = len(nodes)
        fixed = np.r_[fixed, np.zeros((n - n_ends, 3), bool)]
    laws = make_laws([(knit.wale.strain, knit.wale.net_tension), (knit.course.strain, knit.course.net_tension)],
                     index, scale)
    node_mass = np.r_[_corner_shares(net.nodes, net.triangles, n_ends) * knit.areal_mass, np.zeros(n - n_ends)]
    node_mass += _end_shares(strut_mass, edges, n)
    loads = np.zeros((n, 3))
    if design.weighted:
        loads[:, 2] = -GRAVITY * node_mass
    network = build_network(nodes=nodes, edges=edges, is_cable=cable, rest_length=rest, ea=ea, fixed=fixed,
                            loads=loads, ground=design.feet != "none", laws=laws, **(cross.engine if cross else {}))
    return ShellModel(network=network, perturbation=lift, n_struts=s, width=width, wale_angle=phi,
                      node_mass=node_mass, n_cables=c, n_ties=t, **(cross.model if cross else {}))


def pocket_ties(pattern: StrutPattern, net: CableNet, design: Design) -> IntArray:
    """(T, 2) (strut end, membrane node) for every membrane node inside a pocket: the rectangle of
    ``machine.pocket_length`` along the strut by ``pocket_width`` across it, centred on the strut end.

    A strut end bears on its pocket, not on a point of the membrane: on a net fine enough to put nodes
    inside the pocket, a strut end joined to one node would load the membrane at a point, where a
    continuous membrane's stress is singular (refining would raise the largest tension without bound).
    Tied to the end by members as stiff as the strut, the pocket moves as the rigid patch the strut and
    its stiff pocket yarn make of it. A net coarser than the pockets has no node inside one: no ties."""
    xy = net.nodes
    n_ends = len(pattern.ends)
    if net.n_nodes == n_ends:
        return np.zeros((0, 2), np.int64)
    from scipy.spatial import cKDTree

    half_l, half_w = 0.5 * design.machine.pocket_length, 0.5 * design.machine.pocket_width
    tree = cKDTree(xy[n_ends:])
    out = []
    for e in range(n_ends):
        a, b = pattern.ends[e - e % 2], pattern.ends[e - e % 2 + 1]
        u = (b - a) / np.linalg.norm(b - a)
        near = np.asarray(tree.query_ball_point(pattern.ends[e], math.hypot(half_l, half_w) * (1 + 1e-9)), np.int64)
        rel = xy[n_ends + near] - pattern.ends[e]
        inside = (np.abs(rel @ u) <= half_l) & (np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0]) <= half_w)
        out += [(e, n_ends + int(k)) for k in np.sort(near[inside])]
    return np.array(out, np.int64).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class _Crossed:
    """The network's arrays with every crossing strut split at its crossings."""

    nodes: FloatNx3
    lift: FloatNx3
    edges: np.ndarray
    rest: FloatM
    ea: FloatM
    mass: FloatM | None
    index: np.ndarray | None
    scale: np.ndarray | None
    segment_strut: IntArray
    strip_of: IntArray
    """Physical model: the second strut of each crossing whose knit strip was split over the first
    (the second half of each is a cable after the old ones)."""
    engine: dict[str, Any]
    model: dict[str, Any]


def _first_and_second(pattern: StrutPattern, design: Design, pairs: IntArray) -> list[tuple[int, int]]:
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


def _crossed(pattern: StrutPattern, design: Design, nodes: FloatNx3, lift: FloatNx3, edges: np.ndarray,
             rest: FloatM, ea: FloatM, mass: FloatM | None, index: np.ndarray | None, scale: np.ndarray | None,
             strips: int | None = None, on_membrane: IntArray | None = None) -> _Crossed:
    """Split each strut at its crossings: a node on each strut at each crossing (at the flat crossing
    point, lifted like the ends), member k from end 2k to the first, further segments after the cables,
    a hinge of EI (with the sleeve's knock-down) at each crossing node, and a contact per crossing with
    the first-inserted strut on the membrane side: up at the start (the membrane is knitted flat, the
    struts go in on top of it, and the shell is then turned over: the membrane is outside, paper
    Sec. 4.3), at least ``design.contact_gap`` from the second.

    ``strips`` (physical model: the member index of strut 0's knit strip): the strip along each
    second strut passes over the first strut's crossing node. The first strut lies on the membrane,
    the second touches it only at its ends (paper Sec. 4.3: it "stretches the membrane into an arc
    dependent on the cross section of the first strut"), so the membrane along the second strut
    runs from its end over the first strut to its other end.

    ``on_membrane`` (a resolution level: the membrane node at each crossing, the struts' lines being mesh
    edges): the first strut's crossing node is that membrane node, so the knit under the second strut
    passes over the first strut there; only the second strut gets a node of its own."""
    pairs, where = crossings(pattern)
    n0 = len(nodes)
    start = pattern.ends[2 * pairs[:, 0]]
    points = start + where[:, :1] * (pattern.ends[2 * pairs[:, 0] + 1] - start)
    radius = np.linalg.norm(pattern.ends, axis=1)
    firsts = _first_and_second(pattern, design, pairs)
    node_of = {}  # (strut, crossing) -> node
    chain: dict[int, list[tuple[float, int]]] = {}
    new_points: list[FloatArray] = []
    entries: list[tuple[int, int, float]] = []  # entries: (node, strut, place along it)
    for q, (i, j) in enumerate(pairs):
        for side, strut in enumerate((i, j)):
            if on_membrane is not None and len(on_membrane) and int(strut) == firsts[q][0]:
                node = int(on_membrane[q])  # the first strut lies on the knit: its crossing is a membrane node
            else:
                node = n0 + len(new_points)
                new_points.append(points[q])
            node_of[(int(strut), q)] = node
            entries.append((node, int(strut), float(where[q, side])))
            chain.setdefault(int(strut), []).append((float(where[q, side]), node))
    placed = np.array(new_points, dtype=float).reshape(-1, 2)
    extra = np.c_[placed, np.zeros(len(placed))]
    lift_extra = np.zeros_like(extra)
    dome = np.clip(1.0 - (np.linalg.norm(placed, axis=1) / float(radius.max())) ** 2, 0.0, None)
    lift_extra[:, 2] = design.upward_bias * dome
    table = np.array(entries, dtype=float).reshape(-1, 3)
    edges, rest, ea = edges.copy(), rest.copy(), ea.copy()
    mass = None if mass is None else mass.copy()
    new_edges, new_rest, new_ea, new_mass, owner, hinges = [], [], [], [], [], []
    length = pattern.physical_length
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
            new_edges.append((ids[k], ids[k + 1]))
            new_rest.append(length[strut] * (ts[k + 1] - ts[k]))
            new_ea.append(ea[strut])
            new_mass.append(0.0 if whole is None else whole * (ts[k + 1] - ts[k]))
            owner.append(strut)
            hinges.append((ids[k - 1], ids[k], ids[k + 1]))
    contacts = [(2 * a, node_of[(a, q)], 2 * a + 1, 2 * b, node_of[(b, q)], 2 * b + 1)
                for q, (a, b) in enumerate(firsts)]
    wrap_edges, wrap_rest, wrap_ea, wrap_index, wrap_scale, wrapped = _wrap_strips(
        firsts, pairs, where, node_of, strips, edges, rest, ea, index, scale)
    w = len(wrap_edges)
    e = len(new_edges)
    section = design.strut_section
    engine: dict[str, Any] = dict(
        hinges=hinges, hinge_ei=section.ei * section.sleeve_knockdown,
        contacts=contacts, contact_gap=design.contact_gap, contact_side=(0.0, 0.0, 1.0))
    return _Crossed(
        nodes=np.r_[nodes, extra], lift=np.r_[lift, lift_extra],
        edges=np.vstack([edges, np.array(wrap_edges, dtype=np.int64).reshape(-1, 2),
                         np.array(new_edges, dtype=np.int64).reshape(-1, 2)]),
        rest=np.r_[rest, wrap_rest, new_rest], ea=np.r_[ea, wrap_ea, new_ea],
        mass=None if mass is None else np.r_[mass, np.zeros(w), new_mass],
        index=None if index is None else np.r_[index, np.array(wrap_index).reshape(-1, 2), np.full((e, 2), -1)],
        scale=None if scale is None else np.r_[scale, np.array(wrap_scale).reshape(-1, 2), np.zeros((e, 2))],
        segment_strut=np.array(owner, dtype=np.int64), strip_of=np.array(wrapped, dtype=np.int64), engine=engine,
        model=dict(segment_strut=np.array(owner, dtype=np.int64),
                   contact_struts=np.array(firsts, dtype=np.int64).reshape(-1, 2),
                   crossing_node=table[:, 0].astype(np.int64), crossing_strut=table[:, 1].astype(np.int64),
                   crossing_at=table[:, 2]))


def tributary_widths(xy: FloatArray, edges: np.ndarray, triangles: np.ndarray) -> FloatM:
    """The width (m) of membrane each edge stands for: the cotangent (dual-edge) weight
    ``L (cot a + cot b) / 2`` over the angles opposite the edge in its one or two triangles.

    With it a bar net reproduces the constant-strain triangles' nodal forces of an isotropic
    membrane stress exactly (the cotangent formula: Pinkall and Polthier 1993; for membranes,
    e.g. the bar-net equivalence of a CST in Bletzinger and Ramm's form-finding papers), so a
    uniformly stretched patch carries the material's tension per width on any mesh. A negative
    weight (an obtuse angle facing a boundary edge: a tension-only knit cannot push) becomes 1 % of
    the edge's length; a zero weight (two right angles) stays zero.
    """
    width = np.zeros(len(edges))
    for corner in range(3):
        a = triangles[:, corner]
        b = triangles[:, (corner + 1) % 3]
        c = triangles[:, (corner + 2) % 3]
        u, v = xy[b] - xy[a], xy[c] - xy[a]
        cot = np.einsum("ij,ij->i", u, v) / np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
        opposite = np.linalg.norm(xy[c] - xy[b], axis=1)
        k = edge_index(edges, np.c_[b, c])
        found = k >= 0
        np.add.at(width, k[found], (0.5 * cot * opposite)[found])
    length = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1)
    return np.where(width < -1e-12 * length, 0.01 * length, np.maximum(width, 0.0))


def edge_index(edges: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """For each node pair (either order), the index of the first edge joining them, or -1."""
    n = int(max(edges.max(initial=0), pairs.max(initial=0))) + 1
    keys = np.minimum(edges[:, 0], edges[:, 1]) * n + np.maximum(edges[:, 0], edges[:, 1])
    order = np.argsort(keys, kind="stable")
    wanted = np.minimum(pairs[:, 0], pairs[:, 1]) * n + np.maximum(pairs[:, 0], pairs[:, 1])
    at = np.clip(np.searchsorted(keys[order], wanted), 0, max(len(keys) - 1, 0))
    hit = keys[order][at] == wanted
    return np.where(hit, order[at], -1)


def _corner_shares(xy: FloatArray, tri: np.ndarray, n: int) -> FloatM:
    """Each node's share (m^2) of the flat membrane area: a third of each triangle at each corner."""
    area = triangle_areas(xy, tri)
    out = np.zeros(n)
    for k in range(3):
        np.add.at(out, tri[:, k], area / 3)
    return out


def _end_shares(member_mass: FloatM | None, edges: np.ndarray, n: int) -> FloatM:
    out = np.zeros(n)
    if member_mass is not None:
        np.add.at(out, edges[:, 0], 0.5 * member_mass)
        np.add.at(out, edges[:, 1], 0.5 * member_mass)
    return out


def triangle_areas(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Flat area (m^2) of each triangle."""
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
