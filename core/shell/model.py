"""The shell model builder: struts and cables (or knit strips) with feet on the ground, ready to form-find.

Struts get their physical length as rest length (they push the flat membrane open: the drawn
pocket distance is length / stretch); cables keep their flat lengths; the feet are pinned on the
ground at their flat positions times ``footprint_contraction`` (or on the circle of
``footprint_radius``); the ground is a one-sided
contact; the start is the flat pattern lifted by a dome-shaped ``upward_bias``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from core.engine.laws import make_laws
from core.engine.network import Network, build_network
from core.shell.cable_net import CableNet
from core.shell.crossings import Laps, ModelArrays, split_at_crossings
from core.shell.design import Design
from core.shell.pattern import StrutPattern, petal_piece
from core.types import GRAVITY, FloatArray, FloatM, FloatNx3, IntArray

__all__ = ["DeadLoad", "ShellModel", "build_model", "dart_angles", "dead_load", "edge_index", "sewn_rest",
           "triangle_areas", "tributary_widths"]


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

    def crossing_start(self, ends: FloatNx3, *, whole: bool = False) -> FloatNx3:
        """A start for the crossing model from a form of the struts as straight axial members (the
        strut-end nodes ``ends``): each crossing node on its strut's line; where the two struts of a
        contact pass through each other there (the first strut not on its side by the least gap),
        both crossing nodes moved apart along their common normal until it is. ``whole``: each strut moved
        instead, ends and crossing nodes together, by the sum of its contacts' moves (it stays straight: the knit
        at its pockets takes the move; a kink of centimetres in a tube strains it by per mille, kilonewtons)."""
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
            if whole:  # each strut by the sum of its contacts' shifts
                moves = np.zeros((self.n_struts, 3))
                np.add.at(moves, c[:, 0] // 2, shift)
                np.add.at(moves, c[:, 3] // 2, -shift)
                x[:2 * self.n_struts] += np.repeat(moves, 2, axis=0)
                x[self.crossing_node] += moves[self.crossing_strut]
            else:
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
    dead: DeadLoad | None = None
    """Physical model: the dead load and its parts."""
    triangles: bool = False
    """The membrane is the network's triangles (:mod:`core.engine.elements.membranes`), not knit strips."""
    n_anchors: int = 0
    """Socketed or clamped feet: a fixed anchor node for each, after every other node, and the network's last
    ``n_anchors`` hinges (anchor, foot, the strut's other end) of the feet's rotational stiffness."""
    socket_foot: IntArray = field(default_factory=lambda: np.zeros(0, np.int64))
    """The foot node of each socket (the pattern's feet, in order)."""

    @property
    def sockets(self) -> slice:
        """The sockets' hinges."""
        h = len(self.network.hinges)
        return slice(h - self.n_anchors, h)

    @property
    def n_body(self) -> int:
        """The nodes of the shell itself: all but the sockets' anchors."""
        return self.network.n_nodes - self.n_anchors

    @property
    def pinned(self) -> Network:
        """The network with the feet free to turn (the form-finding's supports: the struts are set into their
        sockets once the form is found, :meth:`seat`)."""
        if not self.n_anchors:
            return self.network
        k = self.network.hinge_stiffness.copy()
        k[self.sockets] = 0.0
        return replace(self.network, hinge_stiffness=k)

    def seat(self, x: FloatNx3) -> FloatNx3:
        """``x`` with each socket's anchor on its strut's line below the foot: the struts set into their sockets
        in the directions they have in ``x`` (their sockets are made to that angle), so no socket holds a
        moment there."""
        if not self.n_anchors:
            return x
        out = np.array(x, dtype=float)
        rows = self.network.hinges[self.sockets]
        d = out[rows[:, 2]] - out[rows[:, 1]]
        out[rows[:, 0]] = out[rows[:, 1]] - d
        return out

    def socket_moments(self, x: FloatNx3) -> FloatArray:
        """Each socket's moment at ``x``, N m (``k sin theta``, the hinge's)."""
        from core.engine.elements.hinges import hinge_moments

        net = self.network
        return hinge_moments(x, net.hinges[self.sockets], net.hinge_stiffness[self.sockets])

    @property
    def cables(self) -> slice:
        """The cable members."""
        s = self.n_struts + self.n_ties
        return slice(s, self.network.n_members if self.n_cables < 0 else s + self.n_cables)

    def membrane_tension(self, x: FloatNx3) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Triangle membrane: (principal tensions per unit rest width (T, 2) N/m, the larger's direction (T, 3),
        its angle to the deformed wale direction (T,) rad in [0, pi/2]) at ``x``."""
        from core.engine.elements import membranes

        data = membranes.bundle(self.network)
        sigma, direction, _ = membranes.stresses(x, data)
        g = np.einsum("tn,tnc->tc", data.coef[:, 0], x[data.nodes])  # F a_wale
        g /= np.maximum(np.linalg.norm(g, axis=1), 1e-300)[:, None]
        cos = np.abs(np.einsum("tc,tc->t", g, direction))
        return sigma, direction, np.arccos(np.clip(cos, 0.0, 1.0))

    def edge_forces(self, net: CableNet, x: FloatNx3, forces: FloatM) -> FloatM:
        """(E,) a force (N) for each edge of the cable net ``net`` this model was built on: the bar net's cable
        forces; for triangles, the adjacent triangles' mean tension along the edge times its cotangent
        width (the bar that would carry the same, for drawing and the free edges' sag)."""
        if not self.triangles:
            return forces[self.cables][:len(net.edges)]
        from core.engine.elements import membranes

        sigma, _ = membranes.nominal_tension(x, membranes.bundle(self.network))
        tri = net.triangles
        pairs = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        owner = np.tile(np.arange(len(tri)), 3)
        k = edge_index(net.edges, pairs)
        d = x[pairs[:, 1]] - x[pairs[:, 0]]
        d /= np.maximum(np.linalg.norm(d, axis=1), 1e-300)[:, None]
        along = np.einsum("pc,pcd,pd->p", d, sigma[owner], d)
        found = k >= 0
        total = np.bincount(k[found], weights=along[found], minlength=len(net.edges))
        count = np.bincount(k[found], minlength=len(net.edges))
        mean = np.where(count > 0, total / np.maximum(count, 1), 0.0)
        return mean * tributary_widths(net.nodes, net.edges, tri)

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


@dataclass(frozen=True)
class DeadLoad:
    """The dead load of a physical shell, kg (times g for newtons)."""

    tubes: float
    sleeves: float
    end_caps: float
    body_yarn: float
    pocket_yarn: float
    knitted_area: float
    """m^2: the knitted pieces' relaxed area (the petal outlines and their own hub triangles; the darts are
    not knitted)."""
    zone_yarns: tuple[float, ...] = ()
    """kg of each knit zone's yarn (``Design.knit_zones``), in their order."""

    @property
    def total(self) -> float:
        return self.tubes + self.sleeves + self.end_caps + self.body_yarn + self.pocket_yarn + sum(self.zone_yarns)

    @property
    def knit(self) -> float:
        return self.body_yarn + self.pocket_yarn + sum(self.zone_yarns)

    def summary(self) -> dict[str, float]:
        """The parts in kg and the total in kg and N."""
        return {"tubes_kg": self.tubes, "sleeves_kg": self.sleeves, "end_caps_kg": self.end_caps,
                "body_yarn_kg": self.body_yarn, "pocket_yarn_kg": self.pocket_yarn,
                "zone_yarn_kg": sum(self.zone_yarns),
                "knitted_area_m2": self.knitted_area, "total_kg": self.total, "total_n": GRAVITY * self.total}


def knitted_area(pattern: StrutPattern) -> float:
    """m^2 of the knitted pieces: each petal's outline and the hub triangle its own hub edge closes."""
    total = 0.0
    for o in pattern.outlines:
        poly = np.vstack([o, [0.0, 0.0]])  # hub-right, tip-right, tip-left, hub-left, centre
        x, y = poly[:, 0], poly[:, 1]
        total += 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    return total


def dead_load(pattern: StrutPattern, design: Design) -> DeadLoad:
    """The dead load as the knit plan and the struts make it: body yarn over the knitted area (one pixel a
    body stitch of ``course_height`` by ``wale_width``, each a ``loop_length`` of yarn of ``body_denier``),
    each knit zone's yarn over its band (its plies and denier), the pocket yarn of every strut end's pocket
    (tubular: two layers) and its reinforcement, taken off the knit where its strut end lies, the tubes,
    sleeves and end caps (core.knit.plan counts the same stitches one by one; the tests compare)."""
    m, section = design.machine, design.strut_section
    stitch = m.course_height * m.wale_width
    per_stitch = zone_stitch_masses(design)
    pocket_per_stitch = design.pocket_yarn.plies * m.loop_length * m.pocket_denier / 9000.0 / 1000.0
    # a pocket is sized in the pocket yarn's stitches and drawn on the body grid (one pixel a body stitch)
    along = m.pocket_length * m.course_height / m.pocket_course_height
    across = m.pocket_width * m.wale_width / m.pocket_wale_width
    pocket = along * across
    reinforced = (along + 2 * m.reinforcement_margin) * (across + 2 * m.reinforcement_margin)
    n_ends = 2 * pattern.n_struts
    area = knitted_area(pattern)
    piece, length, petals = petal_piece(design), design.petal_length, len(pattern.axes)
    zoned = [petals * band_area(piece, z.start * length, z.end * length) for z in design.knit_zones]
    s = np.sum(pattern.ends * pattern.axes[pattern.end_petal], axis=1) - design.hub_radius
    ends_in = np.bincount(design.zone_of(s), minlength=len(per_stitch)) if design.knit_zones else [n_ends]
    knits = [(a - e * reinforced) / stitch * w for a, e, w in zip([area - sum(zoned), *zoned], ends_in, per_stitch,
                                                                   strict=True)]
    pockets = n_ends * (reinforced - pocket + 2 * pocket) / stitch * pocket_per_stitch
    return DeadLoad(tubes=float(section.mass_per_length * pattern.physical_length.sum()),
                    sleeves=section.sleeve_mass * pattern.n_struts, end_caps=section.end_cap_mass * n_ends,
                    body_yarn=float(knits[0]), pocket_yarn=float(pockets), knitted_area=area,
                    zone_yarns=tuple(float(v) for v in knits[1:]))


def zone_stitch_masses(design: Design) -> FloatM:
    """kg a stitch of the body knit, then of each knit zone (its plies and denier, the body's loop length)."""
    m = design.machine
    return np.array([design.knit.plies * m.loop_length * m.body_denier / 9000.0 / 1000.0]
                    + [z.knit.plies * m.loop_length * (m.body_denier if z.denier is None else z.denier) / 9000.0
                       / 1000.0 for z in design.knit_zones])


def band_area(piece: FloatArray, lo: float, hi: float) -> float:
    """m^2 of a convex piece (s, t corners) between s = lo and s = hi (clipped by the two lines)."""
    poly = [tuple(p) for p in piece]
    for sign, bound in ((1.0, lo), (-1.0, hi)):
        out: list[tuple[float, float]] = []
        for a, b in zip(poly, poly[1:] + poly[:1], strict=True):
            da, db = sign * (a[0] - bound), sign * (b[0] - bound)
            if da >= 0:
                out.append(a)
            if da * db < 0:
                u = da / (da - db)
                out.append((a[0] + u * (b[0] - a[0]), a[1] + u * (b[1] - a[1])))
        poly = out
        if not poly:
            return 0.0
    x, y = np.array(poly).T
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def dart_angles(pattern: StrutPattern) -> FloatArray:
    """(P,) the angle (rad) of the dart after each petal: between its hub-left corner and the next petal's
    hub-right corner, seen from the centre. The knit plan sews each dart shut."""
    o = pattern.outlines
    left = np.arctan2(o[:, 3, 1], o[:, 3, 0])
    right = np.arctan2(np.roll(o[:, 0, 1], -1), np.roll(o[:, 0, 0], -1))
    return np.mod(right - left, 2 * np.pi) if len(o) > 1 else np.zeros(len(o))


def node_petals(pattern: StrutPattern, xy: FloatArray) -> IntArray:
    """Each flat node's petal: the one whose axis is nearest in angle (the darts' bisectors divide them)."""
    return np.asarray(np.argmax(xy @ pattern.axes.T, axis=1), np.int64)


def sewn_rest(pattern: StrutPattern, xy: FloatArray, triangles: IntArray) -> FloatArray:
    """(T, 3, 2) each triangle's rest corners with the hub's darts sewn: a corner on the next petal (across a
    dart from the triangle's first node's petal) is turned about the centre by the dart's angle, the previous
    petal's by minus the previous dart's, so the fabric across a seam has the length the sewn knit gives it.
    Triangles inside one petal keep their flat shape."""
    n = len(pattern.axes)
    rest = xy[triangles].copy()
    if n < 2:
        return rest
    petal = node_petals(pattern, xy)[triangles]
    dart = dart_angles(pattern)
    ref = petal[:, 0]
    for k in (1, 2):
        nxt = petal[:, k] == (ref + 1) % n
        prv = petal[:, k] == (ref - 1) % n
        turn = np.where(nxt, -dart[ref], np.where(prv, dart[(ref - 1) % n], 0.0))
        c, s_ = np.cos(turn), np.sin(turn)
        p = rest[:, k]
        rest[:, k] = np.c_[c * p[:, 0] - s_ * p[:, 1], s_ * p[:, 0] + c * p[:, 1]]
    return rest


@dataclass(frozen=True)
class _Choice:
    """What the builder builds: crossing contact, the ground under the feet, self-weight."""

    contact: bool
    ground: bool
    weighted: bool


def build_model(pattern: StrutPattern, net: CableNet, design: Design, *, contact: bool | None = None,
                ground: bool | None = None, weighted: bool | None = None, laps: Laps | None = None) -> ShellModel:
    """The shell model of ``design`` on the cable net ``net``. Each of ``contact`` (crossing struts split,
    bending and bearing on each other), ``ground`` (feet pinned on the ground, which the free nodes stay
    above; False: a free piece) and ``weighted`` (self-weight) is as the design says unless given. ``laps``
    (triangles with contact): contacts at the laps between units a form has (:func:`core.shell.crossings.find_laps`)
    beside the crossings inside units."""
    choice = _Choice(design.crossing_contact if contact is None else contact,
                     design.feet != "none" if ground is None else ground,
                     design.weighted if weighted is None else weighted)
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
        if design.membrane_elements == "triangles":
            model = _triangles(pattern, net, design, choice, nodes, fixed, lift, laps)
        else:
            model = _physical(pattern, net, design, choice, nodes, fixed, lift)
        return _socketed(model, pattern, design) if choice.ground else model
    return _linear(pattern, net, design, choice, nodes, fixed, lift)


def _socketed(model: ShellModel, pattern: StrutPattern, design: Design) -> ShellModel:
    """``model`` with each foot's rotational stiffness (:class:`core.shell.materials.Footing`) as a hinge to a
    fixed anchor, seated in the start's directions (:meth:`ShellModel.seat` sets them in the found form's)."""
    footing = design.footing
    if footing.kind == "pin":
        return model
    feet = np.asarray(pattern.feet, dtype=np.int64)
    tops = _next_along(model, pattern, feet)
    k = footing.rotational_stiffness(design.strut_section, pattern.physical_length[pattern.strut_of(feet)])
    net = model.network
    x = net.nodes + model.perturbation
    network = net.with_anchored_hinges(2 * x[feet] - x[tops], np.c_[feet, tops], k)
    perturbation = np.r_[model.perturbation, np.zeros((len(feet), 3))]
    node_mass = None if model.node_mass is None else np.r_[model.node_mass, np.zeros(len(feet))]
    return replace(model, network=network, perturbation=perturbation, node_mass=node_mass, n_anchors=len(feet),
                   socket_foot=feet)


def _next_along(model: ShellModel, pattern: StrutPattern, ends: IntArray) -> IntArray:
    """Each strut end's neighbour along its strut: its first crossing node (crossing contact), else the other end."""
    out = pattern.other_end(ends).copy()
    for i, e in enumerate(ends):
        k = int(e) // 2
        mine = np.flatnonzero(model.crossing_strut == k)
        if len(mine):
            at = model.crossing_at[mine]
            out[i] = model.crossing_node[mine[np.argmin(at) if e % 2 == 0 else np.argmax(at)]]
    return out


def _linear(pattern: StrutPattern, net: CableNet, design: Design, choice: _Choice, nodes: FloatNx3,
            fixed: np.ndarray, lift: FloatNx3) -> ShellModel:
    """Struts of ``strut_ea`` and cables of ``cable_ea``: the abstract model of the form-finding."""
    n_ends = net.n_nodes
    s = pattern.n_struts
    struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
    edges = np.vstack([struts, net.edges])
    rest = np.r_[pattern.physical_length, net.rest_length]
    ea = np.r_[np.full(s, design.strut_ea), net.ea]
    cable = np.r_[np.zeros(s, bool), np.ones(len(net.edges), bool)]
    mass = None
    node_mass = None
    if choice.weighted:
        section = design.strut_section
        per_length = design.strut_mass_per_length
        strut_mass = (section.mass_per_length * pattern.physical_length + section.sleeve_mass
                      if per_length is None else per_length * pattern.physical_length)
        mass = np.r_[strut_mass, np.zeros(len(net.edges))]
        areal = (design.knit.plied().areal_mass if design.membrane_mass_per_area is None
                 else design.membrane_mass_per_area)
        # membrane weight: each triangle's flat area shared by its three corners
        node_mass = _corner_shares(net.nodes, net.triangles, n_ends) * areal
    arrays = ModelArrays(nodes, lift, edges, rest, ea, mass)
    cross = split_at_crossings(pattern, design, arrays, on_membrane=net.crossing_nodes) if choice.contact else None
    if cross is not None:
        arrays = cross.arrays
        nodes, lift, edges, mass = arrays.nodes, arrays.lift, arrays.edges, arrays.mass
        cable = np.r_[cable, np.zeros(len(cross.segment_strut), bool)]
        fixed = np.r_[fixed, np.zeros((len(nodes) - n_ends, 3), bool)]
        if node_mass is not None:
            node_mass = np.r_[node_mass, np.zeros(len(nodes) - n_ends)]
    network = build_network(nodes=nodes, edges=edges, is_cable=cable, rest_length=arrays.rest, ea=arrays.ea,
                            fixed=fixed, member_mass=mass, ground=choice.ground, **(cross.engine if cross else {}))
    if node_mass is not None:
        loads = network.loads.copy()
        loads[:, 2] -= GRAVITY * node_mass
        network = network.with_loads(loads)
        node_mass = node_mass + _end_shares(mass, edges, len(nodes))
    return ShellModel(network=network, perturbation=lift, n_struts=s, node_mass=node_mass,
                      n_cables=len(net.edges), **(cross.model if cross else {}))


def _physical(pattern: StrutPattern, net: CableNet, design: Design, choice: _Choice, nodes: FloatNx3,
              fixed: np.ndarray, lift: FloatNx3) -> ShellModel:
    """Struts of the real section; every membrane edge a knit strip of its tributary width carrying
    the knit's tension per width (wale- and course-wise curves blended by the edge's direction);
    one strip along each strut, stretched by it; self-weight as in 0.12.0, for comparison and for the
    studies calibrated on it: the knit's ``areal_mass`` on the net's triangles, the tubes and sleeves (the
    triangles weigh the knit plan's yarn and the end caps too, :func:`dead_load`)."""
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
    knit = design.knit.plied()
    index = np.r_[np.full((s + t, 2), -1), np.tile([0, 1], (c, 1))]
    scale = np.r_[np.zeros((s + t, 2)), np.c_[width * np.cos(phi) ** 2, width * np.sin(phi) ** 2]]
    nominal = width * knit.wale.tangent(1.0)  # a knit strip's tangent at 100 % strain: the force floor
    ea = np.r_[np.full(s, section.ea), tie_ea(section.ea, tie_rest, pattern), np.maximum(nominal, 1e-9)]
    strut_mass = np.r_[section.mass_per_length * pattern.physical_length + section.sleeve_mass, np.zeros(t + c)]
    arrays = ModelArrays(nodes, lift, edges, rest, ea, strut_mass, index, scale)
    cross = split_at_crossings(pattern, design, arrays, strips=s + t + len(net.edges),
                               on_membrane=net.crossing_nodes) if choice.contact else None
    n = n_ends
    if cross is not None:
        arrays = cross.arrays
        wraps = cross.strip_of
        width, phi = np.r_[width, width[len(net.edges) + wraps]], np.r_[phi, phi[len(net.edges) + wraps]]
        cable = np.r_[cable, np.ones(len(wraps), bool), np.zeros(len(cross.segment_strut), bool)]
        c += len(wraps)
        n = len(arrays.nodes)
        fixed = np.r_[fixed, np.zeros((n - n_ends, 3), bool)]
    assert arrays.mass is not None and arrays.index is not None and arrays.scale is not None
    laws = make_laws([(knit.wale.strain, knit.wale.net_tension), (knit.course.strain, knit.course.net_tension)],
                     arrays.index, arrays.scale)
    node_mass = np.r_[_corner_shares(net.nodes, net.triangles, n_ends) * knit.areal_mass, np.zeros(n - n_ends)]
    node_mass += _end_shares(arrays.mass, arrays.edges, n)
    loads = np.zeros((n, 3))
    if choice.weighted:
        loads[:, 2] = -GRAVITY * node_mass
    network = build_network(nodes=arrays.nodes, edges=arrays.edges, is_cable=cable, rest_length=arrays.rest,
                            ea=arrays.ea, fixed=fixed, loads=loads, ground=choice.ground, laws=laws,
                            **(cross.engine if cross else {}))
    return ShellModel(network=network, perturbation=arrays.lift, n_struts=s, width=width, wale_angle=phi,
                      node_mass=node_mass, n_cables=c, n_ties=t, **(cross.model if cross else {}))


WRINKLED = 1e-3
"""A triangle whose smaller principal tension is below this share of its larger one is wrinkled (or, with
both zero, slack)."""


def _triangles(pattern: StrutPattern, net: CableNet, design: Design, choice: _Choice, nodes: FloatNx3,
               fixed: np.ndarray, lift: FloatNx3, laps: Laps | None = None) -> ShellModel:
    """Struts of the real section in a membrane of constant-strain triangles of the knit: the flat pattern as
    its rest shape with the hub's darts sewn, wale, course and two diagonal fibre families (the knit's
    curves less the diagonals' share, the diagonals its shear rigidity); the pocket ties of a resolution
    level; the dead load of the knit plan, the tubes, sleeves and end caps."""
    from core.engine.laws import make_fibre_laws

    n_ends = net.n_nodes
    s = pattern.n_struts
    section = design.strut_section
    struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
    ties = pocket_ties(pattern, net, design)
    t = len(ties)
    tie_rest = np.linalg.norm(net.nodes[ties[:, 1]] - net.nodes[ties[:, 0]], axis=1)
    edges = np.vstack([struts, ties]) if t else struts
    rest = np.r_[pattern.physical_length, tie_rest]
    tri = net.triangles
    assert net.node_axis is not None
    wale = net.node_axis[tri[:, 0]]
    wale = wale / np.linalg.norm(wale, axis=1)[:, None]
    course = np.c_[-wale[:, 1], wale[:, 0]]
    r2 = np.sqrt(0.5)
    directions = np.stack([wale, course, r2 * (wale + course), r2 * (wale - course)], axis=1)
    zone = triangle_zones(net, design)
    laws = make_fibre_laws([law for knit in design.knits() for law in knit.fibre_tables()])
    table = 3 * zone[:, None] + np.array([0, 1, 2, 2], np.int64)
    dead = dead_load(pattern, design)
    if design.knit_zones:  # each triangle's area at its knit's stitch mass, scaled to the knit plan's yarn
        area_share = _corner_shares(net.nodes, tri, n_ends, zone_stitch_masses(design)[zone])
    else:
        area_share = _corner_shares(net.nodes, tri, n_ends)
    knit_mass = area_share * (dead.knit / float(area_share.sum()))
    strut_mass = (section.mass_per_length * pattern.physical_length + section.sleeve_mass
                  + 2 * section.end_cap_mass)
    arrays = ModelArrays(nodes, lift, edges, rest, np.r_[np.full(s, section.ea), tie_ea(section.ea, tie_rest, pattern)],
                         np.r_[strut_mass, np.zeros(t)])
    cross = split_at_crossings(pattern, design, arrays, on_membrane=net.crossing_nodes,
                               laps=laps) if choice.contact else None
    if cross is not None:
        arrays = cross.arrays
        fixed = np.r_[fixed, np.zeros((len(arrays.nodes) - n_ends, 3), bool)]
        # the contacts as stiff as half the shortest strut (EA / L): an overlap of microns under newtons, and a
        # contact force resolved to 1e-8 N at metres from the origin (the engine's default, a hundred times
        # stiffer, resolves 1e-6 N there: above a relative residual of 1e-9 of the pavilion's forces)
        cross.engine["contact_stiffness"] = section.ea / (0.5 * float(pattern.physical_length.min()))
    n = len(arrays.nodes)
    node_mass = np.r_[knit_mass, np.zeros(n - n_ends)] + _end_shares(arrays.mass, arrays.edges, n)
    loads = np.zeros((n, 3))
    if choice.weighted:
        loads[:, 2] = -GRAVITY * node_mass
    network = build_network(nodes=arrays.nodes, edges=arrays.edges, is_cable=np.zeros(len(arrays.edges), bool),
                            rest_length=arrays.rest, ea=arrays.ea, fixed=fixed, loads=loads, ground=choice.ground,
                            membranes=tri, membrane_rest=sewn_rest(pattern, net.nodes, tri),
                            membrane_directions=directions, membrane_laws=laws, membrane_table=table,
                            membrane_weight=np.ones((len(tri), 4)), **(cross.engine if cross else {}))
    if cross is not None and laps is not None and len(laps.pairs):  # each lap on its side as the form has it
        network = network.with_contacts(cross.lap_contacts, design.contact_gap, laps.sign,
                                        cross.engine["contact_stiffness"])
    if cross is not None and design.crossing_friction == "stick":
        network = network.with_contact_stick(stick_stiffness(design, pattern))
    return ShellModel(network=network, perturbation=arrays.lift, n_struts=s, node_mass=node_mass, n_cables=0,
                      n_ties=t, dead=dead, triangles=True, **(cross.model if cross else {}))


STICK_TILT = 0.01
"""The stuck contacts' tangential stiffness k_t is set so that the tilt stiffness k_t d^2 it adds between two
struts (the spring measures the axes' offset across the current normal, so a strut rolling over the other is
resisted too, :mod:`core.engine.elements.contacts`) is this share of the shortest strut's EI / L."""


def stick_stiffness(design: Design, pattern: StrutPattern) -> float:
    """N/m: the tangential stiffness of a stuck crossing (:data:`STICK_TILT`): about 4.6 kN/m on the pavilion, a
    slip of a millimetre under 5 N."""
    section = design.strut_section
    ei = section.ei * section.sleeve_knockdown
    return STICK_TILT * ei / (float(pattern.physical_length.min()) * design.contact_gap**2)


def tie_ea(strut_ea: float, tie_rest: FloatM, pattern: StrutPattern) -> FloatM:
    """EA (N) of the pocket ties: each as stiff (EA / L) as the shortest strut, so the pocket moves with
    its strut end as a rigid patch would, without ties of centimetres as stiff as a whole tube (EA/L a
    hundred times the struts': a tangent conditioned by them alone)."""
    return strut_ea * tie_rest / float(pattern.physical_length.min())


def pocket_ties(pattern: StrutPattern, net: CableNet, design: Design) -> IntArray:
    """(T, 2) (strut end, membrane node) for every membrane node inside a pocket: the rectangle of
    ``machine.pocket_length`` along the strut by ``pocket_width`` across it, centred on the strut end.

    A strut end bears on its pocket, not on a point of the membrane: on a net fine enough to put nodes
    inside the pocket, a strut end joined to one node would load the membrane at a point, where a
    continuous membrane's stress is singular (refining would raise the largest tension without bound).
    Tied to the end by members as stiff as the strut, the pocket moves as the rigid patch the strut and
    its stiff pocket yarn make of it (:func:`tie_ea`). A net coarser than the pockets has no node inside one:
    no ties."""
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


def triangle_zones(net: CableNet, design: Design) -> IntArray:
    """(T,) each membrane triangle's knit (:meth:`Design.zone_of` of its flat centroid along its first corner's
    petal): 0 the body knit, k + 1 the zone ``knit_zones[k]``."""
    tri = net.triangles
    if not design.knit_zones:
        return np.zeros(len(tri), np.int64)
    assert net.node_axis is not None
    axis = net.node_axis[tri[:, 0]]
    axis = axis / np.linalg.norm(axis, axis=1)[:, None]
    s = np.einsum("ij,ij->i", net.nodes[tri].mean(axis=1), axis) - design.hub_radius
    return design.zone_of(s)


def _corner_shares(xy: FloatArray, tri: np.ndarray, n: int, weight: FloatM | None = None) -> FloatM:
    """Each node's share (m^2, times ``weight`` of its triangle) of the flat membrane area: a third of each
    triangle at each corner."""
    area = triangle_areas(xy, tri) if weight is None else triangle_areas(xy, tri) * weight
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
