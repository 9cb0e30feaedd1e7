"""The network of struts and cables, validated and assembled once.

A :class:`Network` holds plain arrays, built once by :func:`build_network`
(which validates every rule and names the node or member that breaks it) and
read by every solver. :class:`NetworkSpec` is the JSON front door used by the
command line and the API.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field, replace
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from core.engine.laws import FibreLaws, MemberLaws
from core.types import GRAVITY, BoolArray, BoolM, BoolNx3, FloatArray, FloatM, FloatNx3, IntArray, IntMx2

__all__ = [
    "BendSpec",
    "ContactSpec",
    "FibreLawSpec",
    "FibreSpec",
    "MembraneSpec",
    "MemberSpec",
    "Network",
    "NetworkError",
    "NetworkSpec",
    "SupportSpec",
    "LoadSpec",
    "build_network",
    "network_from_spec",
    "rest_geometry",
]


CONTACT_PENALTY = 100.0
"""A contact's default penalty stiffness over the stiffest member at its two crossing nodes (EA / L0):
the overlap under a contact force is a hundredth of that member's own shortening under it."""
FORCE_FLOOR_STRAIN = 1e-6
"""Strain of the softest member whose force is the smallest relative-residual denominator."""


class NetworkError(ValueError):
    """A network breaks a rule; ``field`` names the offending item (``members[3].rest_length``)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


_DERIVED: weakref.WeakKeyDictionary[Network, dict[str, Any]] = weakref.WeakKeyDictionary()
"""Each live network's derived numbers (:meth:`Network.derived`)."""


@dataclass(frozen=True, eq=False)
class Network:
    """Nodes (m), members and supports of a strut-and-cable network, as arrays.

    Attributes
    ----------
    nodes : (N, 3) initial coordinates, m.
    edges : (M, 2) member end node indices.
    is_cable : (M,) True for tension-only cables, False for struts.
    rest_length : (M,) unstressed lengths, m (> 0).
    ea : (M,) axial stiffness, N (force per unit strain); spring stiffness ea/rest_length.
    fixed : (N, 3) True where the coordinate is held by a support.
    loads : (N, 3) external nodal forces including self-weight, N.
    ground : one-sided contact z >= 0 for free nodes.
    laws : non-linear force-strain tables for some members (:mod:`core.engine.laws`); for those,
        ``ea`` is only a nominal stiffness (it sets the residual's force floor).
    hinges : (H, 3) node triples (a, b, c) of a bent member: a strut made of the members a-b and
        b-c resists the angle between them (:mod:`core.engine.elements.hinges`).
    hinge_stiffness : (H,) k = 2 EI / (L0_ab + L0_bc), N m: the energy ``k (1 - cos theta)``,
        the discrete elastic rod's bending (a beam's ``EI kappa^2 / 2`` over the two half segments).
    contacts : (C, 6) node rows (a0, a, a1, b0, b, b1) of crossing struts that bear on each other
        (:mod:`core.engine.elements.contacts`): node a of the strut a0-a1 stays at least ``contact_gap`` from
        node b of the strut b0-b1 along their common normal, on the side ``contact_sign``.
    contact_gap : (C,) least distance of the two axes, m.
    contact_sign : (C,) +-1: the first strut lies on the side ``sign (u x w)`` of the second.
    contact_stiffness : (C,) penalty stiffness, N/m.
    folds : (F, 4) node rows (a, b, c, d) of a membrane's bending: the triangles (a, b, c) and
        (a, b, d) on either side of the edge a-b resist their dihedral angle (:mod:`core.engine.elements.folds`).
    fold_stiffness : (F,) k, N m: the energy ``k (1 - n1 . n2)``, ``k theta^2 / 2`` when small.
    membranes : (T, 3) node rows of membrane triangles whose fabric is families of tension-only fibres
        (:mod:`core.engine.elements.membranes`).
    membrane_coef : (T, K, 3) each family's coefficients: its deformed direction ``F a_k = sum c_n x_n``.
    membrane_area : (T,) rest areas, m^2.
    membrane_table : (T, K) each family's law in ``membrane_laws`` (-1: none).
    membrane_weight : (T, K) each family's weight on its law's tension per width.
    membrane_laws : the families' laws (tension per width N/m against strain).
    """

    nodes: FloatNx3
    edges: IntMx2
    is_cable: BoolM
    rest_length: FloatM
    ea: FloatM
    fixed: BoolNx3
    loads: FloatNx3
    ground: bool
    laws: MemberLaws | None = None
    hinges: IntArray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    hinge_stiffness: FloatArray = field(default_factory=lambda: np.zeros(0))
    contacts: IntArray = field(default_factory=lambda: np.zeros((0, 6), np.int64))
    contact_gap: FloatArray = field(default_factory=lambda: np.zeros(0))
    contact_sign: FloatArray = field(default_factory=lambda: np.zeros(0))
    contact_stiffness: FloatArray = field(default_factory=lambda: np.zeros(0))
    contact_held: BoolArray | None = None
    """(C,) or None (none held): contacts held closed, both ways (an active set's closed contacts, see
    :func:`core.engine.solver.solve`'s ``contact_sets``); the others bear one way only."""
    contact_stick: FloatArray | None = None
    """(C,) or None (frictionless): each contact's tangential stiffness while held closed, N/m (friction that
    sticks: the struts do not slide on each other, :mod:`core.engine.elements.contacts`)."""
    folds: IntArray = field(default_factory=lambda: np.zeros((0, 4), np.int64))
    fold_stiffness: FloatArray = field(default_factory=lambda: np.zeros(0))
    membranes: IntArray = field(default_factory=lambda: np.zeros((0, 3), np.int64))
    membrane_coef: FloatArray = field(default_factory=lambda: np.zeros((0, 1, 3)))
    membrane_area: FloatArray = field(default_factory=lambda: np.zeros(0))
    membrane_table: IntArray = field(default_factory=lambda: np.zeros((0, 1), np.int64))
    membrane_weight: FloatArray = field(default_factory=lambda: np.zeros((0, 1)))
    membrane_laws: FibreLaws | None = None

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])

    @property
    def n_members(self) -> int:
        return int(self.edges.shape[0])

    @property
    def free(self) -> BoolNx3:
        return ~self.fixed

    def derived(self, key: str, compute: Any) -> Any:
        """``compute()``, once per network and ``key``: a number or array the solver reads at every step that
        depends on the network alone (a network is immutable)."""
        cache = _DERIVED.get(self)
        if cache is None:
            cache = _DERIVED[self] = {}
        if key not in cache:
            cache[key] = compute()
        return cache[key]

    def force_floor(self) -> float:
        """Smallest force scale (N) for relative residuals: a strain of 1e-6 in the softest member.

        Keeps the relative residual meaningful when every member force is at round-off level
        (a stress-free state), where dividing by the largest force would divide noise by noise.
        """
        return float(self.derived("force_floor", self._force_floor))

    def _force_floor(self) -> float:
        floors = [float(self.ea.min())] if self.n_members else []
        if len(self.membranes) and self.membrane_laws is not None:
            laws = self.membrane_laws
            s0 = (laws.force[:, 1] - laws.force[:, 0]) / (laws.strain[:, 1] - laws.strain[:, 0])
            used = self.membrane_table >= 0
            k = (self.membrane_area[:, None] * self.membrane_weight * s0[np.maximum(self.membrane_table, 0)]
                 * np.abs(self.membrane_coef).max(axis=2))[used]
            k = k[k > 0]
            if k.size:
                floors.append(float(k.min()))
        return FORCE_FLOOR_STRAIN * min(floors, default=1.0)

    def size(self) -> float:
        """Characteristic length (m): the diagonal of the bounding box, or the longest rest length."""
        def compute() -> float:
            span = float(np.linalg.norm(self.nodes.max(axis=0) - self.nodes.min(axis=0)))
            return max(span, float(self.rest_length.max(initial=0.0)), 1e-300)
        return float(self.derived("size", compute))

    def renumbered(self, permutation: np.ndarray) -> Network:
        """The same network with node ``k`` moved to position ``permutation[k]``."""
        perm = np.asarray(permutation, dtype=np.int64)
        inverse = np.empty_like(perm)
        inverse[perm] = np.arange(perm.size)
        return replace(self, nodes=self.nodes[inverse], edges=perm[self.edges], fixed=self.fixed[inverse],
                       loads=self.loads[inverse], hinges=perm[self.hinges], contacts=perm[self.contacts],
                       folds=perm[self.folds], membranes=perm[self.membranes])

    def scaled(self, length: float = 1.0, force: float = 1.0) -> Network:
        """The same network in other units: lengths times ``length``, forces times ``force``."""
        return replace(self, nodes=self.nodes * length, rest_length=self.rest_length * length, ea=self.ea * force,
                       loads=self.loads * force, laws=None if self.laws is None else self.laws.scaled(force),
                       hinge_stiffness=self.hinge_stiffness * force * length,
                       fold_stiffness=self.fold_stiffness * force * length,
                       contact_gap=self.contact_gap * length,
                       contact_stiffness=self.contact_stiffness * force / length,
                       contact_stick=None if self.contact_stick is None else self.contact_stick * force / length,
                       membrane_coef=self.membrane_coef / length, membrane_area=self.membrane_area * length**2,
                       membrane_weight=self.membrane_weight * force / length)

    def with_anchored_hinges(self, anchors: FloatNx3, joints: IntArray, stiffness: FloatArray) -> Network:
        """The same network with rotational springs to fixed directions: for each row ``(b, c)`` of ``joints``
        a fixed node at ``anchors[i]``, appended after the nodes, and a hinge (anchor, b, c) of stiffness
        ``stiffness[i]`` (N m per radian; 0 allowed, a spring switched off). The member b-c then resists
        turning away from the direction anchor -> b with the moment ``k sin(theta)`` about b: a strut end
        held in a socket, a clamp. The anchor carries the reaction of the couple; move it (:meth:`at`)
        to set the direction the spring is free in."""
        anchors = np.asarray(anchors, dtype=np.float64).reshape(-1, 3)
        joints = np.asarray(joints, dtype=np.int64).reshape(-1, 2)
        k = np.asarray(stiffness, dtype=np.float64).reshape(-1)
        n, f = self.n_nodes, len(anchors)
        if len(joints) != f or len(k) != f:
            raise NetworkError("anchors", f"needs one joint and one stiffness per anchor ({f}), got "
                                          f"{len(joints)} and {len(k)}")
        _finite("anchors", anchors)
        if f and (joints.min() < 0 or joints.max() >= n or np.any(joints[:, 0] == joints[:, 1])):
            raise NetworkError("anchors", f"joints must be two distinct nodes in 0..{n - 1}")
        if not np.all(np.isfinite(k) & (k >= 0.0)):
            raise NetworkError("anchors", "stiffness must be finite and >= 0, N m per radian")
        rows = np.c_[n + np.arange(f), joints]
        return replace(self, nodes=np.r_[self.nodes, anchors], fixed=np.r_[self.fixed, np.ones((f, 3), bool)],
                       loads=np.r_[self.loads, np.zeros((f, 3))], hinges=np.r_[self.hinges, rows].astype(np.int64),
                       hinge_stiffness=np.r_[self.hinge_stiffness, k])

    def with_contacts(self, rows: IntArray, gap: float, sign: FloatArray, stiffness: float) -> Network:
        """The same network with more contacts (rows a0, a, a1, b0, b, b1), each with its side's ``sign`` given
        (+-1: node a on the side ``sign (u x w)`` of node b, as a form has them) rather than found at the start."""
        rows = np.asarray(rows, dtype=np.int64).reshape(-1, 6)
        sign = np.asarray(sign, dtype=np.float64).reshape(-1)
        n = self.n_nodes
        if len(sign) != len(rows) or not np.all(np.abs(sign) == 1.0):
            raise NetworkError("contact_sign", f"needs one sign (+1 or -1) per contact ({len(rows)})")
        if len(rows) and (rows.min() < 0 or rows.max() >= n):
            raise NetworkError("contacts", f"node indices must be in 0..{n - 1}")
        if not (np.isfinite(gap) and gap > 0):
            raise NetworkError("contact_gap", f"must be a finite number > 0, m (got {gap})")
        if not (np.isfinite(stiffness) and stiffness > 0):
            raise NetworkError("contact_stiffness", f"must be a finite number > 0, N/m (got {stiffness})")
        held = None if self.contact_held is None else np.r_[self.contact_held, np.zeros(len(rows), bool)]
        stick = None if self.contact_stick is None else np.r_[self.contact_stick, np.zeros(len(rows))]
        return replace(self, contacts=np.r_[self.contacts, rows], contact_gap=np.r_[self.contact_gap,
                                                                                     np.full(len(rows), gap)],
                       contact_sign=np.r_[self.contact_sign, sign],
                       contact_stiffness=np.r_[self.contact_stiffness, np.full(len(rows), stiffness)],
                       contact_held=held, contact_stick=stick)

    def with_contact_stick(self, stiffness: FloatArray | float | None) -> Network:
        """The same network with each contact's tangential stiffness while held (N/m; 0 or None: frictionless)."""
        if stiffness is None:
            return replace(self, contact_stick=None)
        k = np.broadcast_to(np.asarray(stiffness, dtype=np.float64), (len(self.contacts),)).copy()
        if not np.all(np.isfinite(k) & (k >= 0.0)):
            raise NetworkError("contact_stick", "must be finite and >= 0, N/m")
        return replace(self, contact_stick=k)

    def with_held_contacts(self, held: BoolArray | None) -> Network:
        """The same network with the contacts ``held`` (C,) held closed both ways (None: none)."""
        if held is None:
            return replace(self, contact_held=None)
        mask = np.asarray(held, dtype=bool).reshape(-1)
        if mask.size != len(self.contacts):
            raise NetworkError("contact_held", f"needs one flag per contact ({len(self.contacts)}), got {mask.size}")
        return replace(self, contact_held=mask)

    def with_loads(self, loads: FloatNx3) -> Network:
        """The same network under other nodal loads (N)."""
        return replace(self, loads=np.asarray(loads, dtype=np.float64))

    def at(self, nodes: FloatNx3) -> Network:
        """The same network starting from other node positions (m)."""
        return replace(self, nodes=np.asarray(nodes, dtype=np.float64))


def _finite(name: str, values: np.ndarray) -> None:
    bad = np.argwhere(~np.isfinite(values))
    if bad.size:
        index = bad[0][0]
        raise NetworkError(f"{name}[{index}]", "must be finite (got NaN or infinity)")


def build_network(
    *,
    nodes: object,
    edges: object,
    is_cable: object,
    rest_length: object,
    ea: object,
    fixed: object | None = None,
    loads: object | None = None,
    member_mass: object | None = None,
    gravity: float = GRAVITY,
    ground: bool = False,
    laws: MemberLaws | None = None,
    hinges: object | None = None,
    hinge_ei: object | None = None,
    contacts: object | None = None,
    contact_gap: object | None = None,
    contact_side: object | None = None,
    contact_stiffness: object | None = None,
    folds: object | None = None,
    fold_stiffness: object | None = None,
    membranes: object | None = None,
    membrane_rest: object | None = None,
    membrane_directions: object | None = None,
    membrane_laws: FibreLaws | None = None,
    membrane_table: object | None = None,
    membrane_weight: object | None = None,
) -> Network:
    """Validate the inputs and assemble a :class:`Network`.

    ``member_mass`` (kg per member) adds self-weight: half of each member's
    weight to each of its end nodes, along -z. ``hinges`` (node triples a, b, c whose a-b and
    b-c are members) with ``hinge_ei`` (bending stiffness EI of each, N m^2) make those members
    one bent strut. ``contacts`` (rows a0, a, a1, b0, b, b1) keep node a of the strut a0-a1 at
    least ``contact_gap`` (m) from node b of the strut b0-b1 along their common normal, the first
    strut on the side ``contact_side`` (a vector, or one per contact) of the second, with a penalty
    ``contact_stiffness`` (N/m; default CONTACT_PENALTY times the stiffest member at a or b).
    ``folds`` (rows a, b, c, d: the triangles a-b-c and a-b-d on either side of the edge a-b) with
    ``fold_stiffness`` (k, N m, one or one per fold) make a membrane resist bending there.
    ``membranes`` (node rows of triangles) with ``membrane_rest`` (T, 3, 2: each corner's rest position in
    the flat pattern, m), ``membrane_directions`` (T, K, 2: each fibre family's direction there),
    ``membrane_laws`` and per family ``membrane_table`` (its law) and ``membrane_weight`` (its weight) make
    a membrane of fibre families (:mod:`core.engine.elements.membranes`). A network of membrane triangles
    needs no members.

    Raises
    ------
    NetworkError
        Naming the node or member and the rule it breaks.
    """
    x = np.array(nodes, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] == 0:
        raise NetworkError("nodes", "must be a non-empty list of [x, y, z] triples")
    _finite("nodes", x)
    n = x.shape[0]
    tri = _membranes(membranes, membrane_rest, membrane_directions, membrane_laws, membrane_table, membrane_weight, n)
    e = _members(edges, n, allow_none=len(tri[0]) > 0)
    m = e.shape[0]
    rest, stiff = _per_member("rest_length", rest_length, m), _per_member("ea", ea, m)
    _positive("rest_length", rest, strict=True)
    _positive("ea", stiff, strict=True)
    cable = np.array(is_cable, dtype=bool).reshape(-1)
    if cable.size == 1:
        cable = np.full(m, bool(cable[0]))
    if cable.size != m:
        raise NetworkError("kind", f"needs one kind per member ({m}), got {cable.size}")

    fix = np.zeros((n, 3), dtype=bool) if fixed is None else np.array(fixed, dtype=bool)
    if fix.shape != (n, 3):
        raise NetworkError("supports", f"fixed mask must have shape ({n}, 3)")
    f = np.zeros((n, 3)) if loads is None else np.array(loads, dtype=np.float64)
    if f.shape != (n, 3):
        raise NetworkError("loads", f"must have shape ({n}, 3)")
    _finite("loads", f)
    if member_mass is not None:
        weight = 0.5 * gravity * _positive("mass", _per_member("mass", member_mass, m), strict=False)
        f = f.copy()
        np.subtract.at(f[:, 2], e[:, 0], weight)
        np.subtract.at(f[:, 2], e[:, 1], weight)
    if laws is not None and laws.index.shape[0] != m:
        raise NetworkError("laws", f"needs one pair of terms per member ({m}), got {laws.index.shape[0]}")
    h, k = _hinges(hinges, hinge_ei, e, rest, n)
    ci, cd, cs, ck = _contacts(contacts, contact_gap, contact_side, contact_stiffness, x, e, rest, stiff)
    fi, fk = _folds(folds, fold_stiffness, x)
    return Network(nodes=x, edges=e, is_cable=cable, rest_length=rest, ea=stiff, fixed=fix, loads=f,
                   ground=bool(ground), laws=laws, hinges=h, hinge_stiffness=k,
                   contacts=ci, contact_gap=cd, contact_sign=cs, contact_stiffness=ck,
                   folds=fi, fold_stiffness=fk, membranes=tri[0], membrane_coef=tri[1], membrane_area=tri[2],
                   membrane_table=tri[3], membrane_weight=tri[4],
                   membrane_laws=membrane_laws if len(tri[0]) else None)


def _node_rows(rows: object, width: int) -> IntArray:
    """``rows`` as an (R, width) array of node indices (hinges, contacts, folds)."""
    a = np.array(rows, dtype=np.int64)
    return a.reshape(-1, width) if a.size else np.zeros((0, width), np.int64)


def _one_each(field: str, values: object | None, count: int, what: str, width: int = 1) -> FloatArray:
    """One value (of ``width`` numbers) for each of ``count`` rows, a single one repeated; a
    NetworkError naming ``field`` otherwise ("needs one {what} (count), got n")."""
    arr = np.array([] if values is None else values, dtype=np.float64)
    arr = arr.reshape(-1, width) if width > 1 else arr.reshape(-1)
    if len(arr) == 1 and count > 1:
        arr = np.repeat(arr, count, axis=0)
    if len(arr) != count:
        raise NetworkError(field, f"needs one {what} ({count}), got {len(arr)}")
    return arr


def _folds(folds: object | None, stiffness: object | None, x: FloatNx3) -> tuple[IntArray, FloatArray]:
    """Fold rows and stiffnesses, checked: four distinct nodes in range, neither triangle degenerate
    at the start, k finite and >= 0."""
    if folds is None:
        return np.zeros((0, 4), np.int64), np.zeros(0)
    f = _node_rows(folds, 4)
    k = _one_each("folds", stiffness, len(f), "stiffness per fold")
    n = len(x)
    for q, row in enumerate(f):
        where = f"folds[{q}]"
        if row.min() < 0 or row.max() >= n:
            raise NetworkError(f"{where}.nodes", f"node indices must be in 0..{n - 1}")
        if len(set(row.tolist())) != 4:
            raise NetworkError(f"{where}.nodes", "needs four distinct nodes (the edge a, b and the wings c, d)")
        if not (np.isfinite(k[q]) and k[q] >= 0.0):
            raise NetworkError(f"{where}.stiffness", f"must be a finite number >= 0 (got {k[q]})")
        a, b, c, d = x[row]
        if min(float(np.linalg.norm(np.cross(b - a, c - a))), float(np.linalg.norm(np.cross(d - a, b - a)))) <= 0.0:
            raise NetworkError(f"{where}.nodes", "a triangle of the fold is degenerate (its three nodes on a line)")
    return f, k


def _contacts(  # noqa: C901 - one check per rule, each naming its field
    contacts: object | None, gap: object | None, side: object | None, stiffness: object | None,
    x: FloatNx3, e: IntMx2, rest: FloatM, ea: FloatM,
) -> tuple[IntArray, FloatArray, FloatArray, FloatArray]:
    """Contact rows, gaps, sides and stiffnesses, checked: six distinct nodes in range, gap finite
    and > 0, the two struts not parallel and the side not in their plane at the start."""
    if contacts is None:
        return np.zeros((0, 6), np.int64), np.zeros(0), np.zeros(0), np.zeros(0)
    c = _node_rows(contacts, 6)
    count = len(c)
    n = len(x)

    if not count:
        return c, np.zeros(0), np.zeros(0), np.zeros(0)

    d = _one_each("contact_gap", gap, count, "value per contact")
    sides = _one_each("contact_side", side if side is not None else [0.0, 0.0, 1.0], count, "value per contact", 3)
    member_k = ea / rest
    node_k = np.zeros(n)
    np.maximum.at(node_k, e[:, 0], member_k)
    np.maximum.at(node_k, e[:, 1], member_k)
    if stiffness is None:
        k = CONTACT_PENALTY * np.maximum(node_k[np.clip(c[:, 1], 0, n - 1)], node_k[np.clip(c[:, 4], 0, n - 1)])
    else:
        k = _one_each("contact_stiffness", stiffness, count, "value per contact")
    sign = np.zeros(count)
    for q, row in enumerate(c):
        where = f"contacts[{q}]"
        if row.min() < 0 or row.max() >= n:
            raise NetworkError(f"{where}.nodes", f"node indices must be in 0..{n - 1}")
        if len(set(row.tolist())) != 6:
            raise NetworkError(f"{where}.nodes",
                               "needs six distinct nodes (a0, a, a1 of one strut, b0, b, b1 of the other)")
        if not (np.isfinite(d[q]) and d[q] > 0.0):
            raise NetworkError(f"{where}.gap", f"must be a finite number > 0 (got {d[q]})")
        if not (np.isfinite(k[q]) and k[q] > 0.0):
            raise NetworkError(f"{where}.stiffness", f"must be a finite number > 0 (got {k[q]})")
        u, w = x[row[2]] - x[row[0]], x[row[5]] - x[row[3]]
        cross = np.cross(u, w)
        size = float(np.linalg.norm(u) * np.linalg.norm(w))
        if not size > 0 or float(np.linalg.norm(cross)) <= 1e-6 * size:
            raise NetworkError(f"{where}.nodes", "the two struts are parallel: their common normal is undefined")
        along = float(cross @ sides[q]) / (float(np.linalg.norm(cross)) * max(float(np.linalg.norm(sides[q])), 1e-300))
        if not abs(along) >= 1e-3:
            raise NetworkError(f"{where}.side", "must point out of the plane of the two struts")
        sign[q] = 1.0 if along > 0 else -1.0
    return c, d, sign, k


def _hinges(hinges: object | None, hinge_ei: object | None, e: IntMx2, rest: FloatM, n: int
            ) -> tuple[IntArray, FloatArray]:
    """Hinge triples and their stiffness 2 EI / (L0_ab + L0_bc), checked: nodes in range and
    distinct, a-b and b-c members, EI finite and > 0."""
    if hinges is None:
        return np.zeros((0, 3), np.int64), np.zeros(0)
    h = _node_rows(hinges, 3)
    ei = _one_each("bending", hinge_ei, len(h), "EI per hinge")
    member = {(int(min(i, j)), int(max(i, j))): k for k, (i, j) in enumerate(e)}
    stiffness = np.zeros(len(h))
    for q, (a, b, c) in enumerate(h):
        if min(a, b, c) < 0 or max(a, b, c) >= n:
            raise NetworkError(f"bending[{q}].nodes", f"node indices must be in 0..{n - 1}")
        if len({int(a), int(b), int(c)}) != 3:
            raise NetworkError(f"bending[{q}].nodes", "needs three distinct nodes")
        if not (np.isfinite(ei[q]) and ei[q] > 0.0):
            raise NetworkError(f"bending[{q}].ei", f"must be a finite number > 0 (got {ei[q]})")
        lengths = []
        for i, j in ((a, b), (b, c)):
            k = member.get((int(min(i, j)), int(max(i, j))))
            if k is None:
                raise NetworkError(f"bending[{q}].nodes", f"nodes {i} and {j} are not joined by a member")
            lengths.append(rest[k])
        stiffness[q] = 2.0 * ei[q] / (lengths[0] + lengths[1])
    return h, stiffness


def _membranes(rows: object | None, rest: object | None, directions: object | None, laws: FibreLaws | None,
               table: object | None, weight: object | None, n: int
               ) -> tuple[IntArray, FloatArray, FloatArray, IntArray, FloatArray]:
    """Triangle rows, family coefficients, rest areas, tables and weights, checked: nodes in range and
    distinct, rest triangles not degenerate, unit directions, tables in range, weights finite >= 0."""
    if rows is None:
        return (np.zeros((0, 3), np.int64), np.zeros((0, 1, 3)), np.zeros(0), np.zeros((0, 1), np.int64),
                np.zeros((0, 1)))
    t = _node_rows(rows, 3)
    count = len(t)
    if laws is None:
        raise NetworkError("membranes.laws", "a membrane needs its fibre laws")
    flat = np.array(rest, dtype=np.float64)
    if flat.shape != (count, 3, 2):
        raise NetworkError("membranes.rest", f"needs (x, y) rest positions of three corners per triangle "
                                             f"({count}, 3, 2), got {flat.shape}")
    _finite("membranes.rest", flat.reshape(count, -1))
    d = np.array(directions, dtype=np.float64)
    if d.ndim != 3 or d.shape[0] != count or d.shape[2] != 2:
        raise NetworkError("membranes.directions", f"needs (T={count}, K, 2) fibre directions, got {d.shape}")
    k = d.shape[1]
    tab = np.array(table, dtype=np.int64).reshape(count, k) if table is not None else np.zeros((count, k), np.int64)
    w = np.array(weight, dtype=np.float64).reshape(count, k) if weight is not None else np.ones((count, k))
    for q in range(count):
        where = f"membranes[{q}]"
        row = t[q]
        if row.min() < 0 or row.max() >= n:
            raise NetworkError(f"{where}.nodes", f"node indices must be in 0..{n - 1}")
        if len(set(row.tolist())) != 3:
            raise NetworkError(f"{where}.nodes", "needs three distinct nodes")
    norm = np.linalg.norm(d, axis=2)
    bad = np.argwhere(~(np.abs(norm - 1.0) <= 1e-9))
    if bad.size:
        raise NetworkError(f"membranes[{bad[0][0]}].directions[{bad[0][1]}]", "must be a unit vector")
    bad = np.argwhere((tab < -1) | (tab >= len(laws.npts)))
    if bad.size:
        raise NetworkError(f"membranes[{bad[0][0]}].table[{bad[0][1]}]", f"must be -1 or in 0..{len(laws.npts) - 1}")
    bad = np.argwhere(~np.isfinite(w) | (w < 0.0))
    if bad.size:
        raise NetworkError(f"membranes[{bad[0][0]}].weight[{bad[0][1]}]", "must be a finite number >= 0")
    u, v = flat[:, 1] - flat[:, 0], flat[:, 2] - flat[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    span = float(np.ptp(flat.reshape(-1, 2), axis=0).max(initial=0.0)) if count else 0.0
    flat_bad = np.flatnonzero(~(area > 1e-12 * max(span, 1e-300) ** 2))
    if flat_bad.size:
        raise NetworkError(f"membranes[{flat_bad[0]}].rest", "the rest triangle is degenerate (its corners on a line)")
    coef, area = rest_geometry(flat, d)
    return t, coef, area, tab, w


def rest_geometry(flat: FloatArray, directions: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(coef (T, K, 3), area (T,)) of triangles with rest corners ``flat`` (T, 3, 2) and fibre
    directions ``directions`` (T, K, 2, unit vectors in the rest plane)."""
    dm = np.stack([flat[:, 1] - flat[:, 0], flat[:, 2] - flat[:, 0]], axis=2)  # (T, 2, 2) columns
    det = dm[:, 0, 0] * dm[:, 1, 1] - dm[:, 0, 1] * dm[:, 1, 0]
    inv = np.stack([np.stack([dm[:, 1, 1], -dm[:, 0, 1]], axis=1),
                    np.stack([-dm[:, 1, 0], dm[:, 0, 0]], axis=1)], axis=1) / det[:, None, None]
    b = np.einsum("tij,tkj->tki", inv, directions)  # (T, K, 2)
    coef = np.stack([-(b[..., 0] + b[..., 1]), b[..., 0], b[..., 1]], axis=2)
    return coef, 0.5 * np.abs(det)


def _members(edges: object, n: int, *, allow_none: bool = False) -> IntMx2:
    """Member end nodes, checked: at least one member (unless ``allow_none``), indices in range, no member
    from a node to itself."""
    e = np.array(edges, dtype=np.int64)
    e = e.reshape(-1, 2) if e.size else np.zeros((0, 2), np.int64)
    if e.shape[0] == 0 and not allow_none:
        raise NetworkError("members", "a network needs at least one member")
    wrong = np.flatnonzero((e < 0).any(axis=1) | (e >= n).any(axis=1) | (e[:, 0] == e[:, 1]))
    if wrong.size:  # report the first offending member, as a loop over them would
        k = int(wrong[0])
        i, j = int(e[k, 0]), int(e[k, 1])
        if not (0 <= i < n):
            raise NetworkError(f"members[{k}].i", f"node index {i} is out of range 0..{n - 1}")
        if not (0 <= j < n):
            raise NetworkError(f"members[{k}].j", f"node index {j} is out of range 0..{n - 1}")
        raise NetworkError(f"members[{k}]", f"joins node {i} to itself")
    return e


def _per_member(name: str, values: object, m: int) -> FloatM:
    """One float per member (a single value is broadcast)."""
    arr = np.array(values, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.full(m, arr[0])
    if arr.size != m:
        raise NetworkError(name, f"needs one value per member ({m}), got {arr.size}")
    return arr


def _positive(name: str, arr: FloatM, *, strict: bool) -> FloatM:
    """``arr`` when every value is finite and > 0 (``strict``) or >= 0; else the first member that is not."""
    bad = np.argwhere(~np.isfinite(arr) | ((arr <= 0.0) if strict else (arr < 0.0)))
    if bad.size:
        k = int(bad[0][0])
        bound = ">" if strict else ">="
        raise NetworkError(f"members[{k}].{name}", f"must be a finite number {bound} 0 (got {arr[k]})")
    return arr


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


MAX_INDEX = 2**31 - 1
"""Largest node index a network file may name."""
MAX_COORDINATE = 1e6
"""m: no coordinate, rest length or length scale beyond 1,000 km (their squares stay far from overflow)."""
MAX_STIFFNESS = 1e15
"""N: the largest EA (a 1 m^2 steel bar is 2e11 N)."""
MAX_FORCE = 1e12
"""N: the largest load component."""
Coordinate = Annotated[float, Field(ge=-MAX_COORDINATE, le=MAX_COORDINATE, allow_inf_nan=False)]
Force = Annotated[float, Field(ge=-MAX_FORCE, le=MAX_FORCE, allow_inf_nan=False)]
Index = Annotated[int, Field(ge=0, le=MAX_INDEX)]


class MemberSpec(_Strict):
    i: Index = Field(description="first end node index")
    j: Index = Field(description="second end node index")
    kind: Literal["strut", "cable"]
    rest_length: float = Field(gt=0, le=MAX_COORDINATE, allow_inf_nan=False, description="unstressed length, m")
    ea: float = Field(gt=0, le=MAX_STIFFNESS, allow_inf_nan=False, description="axial stiffness, N")
    mass: float = Field(default=0.0, ge=0, le=1e9, allow_inf_nan=False, description="member mass, kg")


class BendSpec(_Strict):
    nodes: tuple[Index, Index, Index] = Field(description="a, b, c: the members a-b and b-c are one strut bent at b")
    ei: float = Field(gt=0, le=MAX_STIFFNESS, allow_inf_nan=False, description="bending stiffness EI, N m^2")


class ContactSpec(_Strict):
    first: tuple[Index, Index, Index] = Field(description="a0, a, a1: the strut that lies on the given side, "
                                                         "a its node at the crossing")
    second: tuple[Index, Index, Index] = Field(description="b0, b, b1: the strut it bears on")
    gap: float = Field(gt=0, le=MAX_COORDINATE, allow_inf_nan=False,
                       description="least distance of the two axes, m (the tubes' radii and what lies between)")
    side: tuple[Coordinate, Coordinate, Coordinate] = Field(
        default=(0.0, 0.0, 1.0), description="direction from the second strut to the first at the start")
    stiffness: float | None = Field(default=None, gt=0, le=MAX_STIFFNESS, allow_inf_nan=False,
                                    description="penalty, N/m (default: 100 times the stiffest member there)")


class FibreSpec(_Strict):
    direction: tuple[Coordinate, Coordinate] = Field(description="the family's direction in the rest plane "
                                                                 "(normalized)")
    law: Index = Field(description="index into fibre_laws")
    weight: float = Field(default=1.0, ge=0, le=1e6, allow_inf_nan=False, description="factor on the law's tension")


class FibreLawSpec(_Strict):
    strain: list[float] = Field(min_length=2, max_length=64, description="engineering strains, from 0")
    tension: list[float] = Field(min_length=2, max_length=64, description="tension per width at each strain, N/m")


class MembraneSpec(_Strict):
    nodes: tuple[Index, Index, Index] = Field(description="the triangle's nodes")
    rest: tuple[tuple[Coordinate, Coordinate], tuple[Coordinate, Coordinate], tuple[Coordinate, Coordinate]] | None = (
        Field(default=None, description="each corner's rest position (x, y), m; unset: the nodes' own (x, y)"))
    fibres: list[FibreSpec] = Field(min_length=1, max_length=8, description="the fabric's fibre families")


class SupportSpec(_Strict):
    node: Index
    fix: tuple[bool, bool, bool] = (True, True, True)


class LoadSpec(_Strict):
    node: Index
    force: tuple[Force, Force, Force] = Field(description="nodal force, N")


class NetworkSpec(_Strict):
    """The JSON form of a network (``knitshell formfind FILE.json``)."""

    nodes: list[tuple[Coordinate, Coordinate, Coordinate]] = Field(min_length=1, description="coordinates, m")
    members: list[MemberSpec] = Field(default_factory=list, description="at least one, unless there are membranes")
    supports: list[SupportSpec] = Field(default_factory=list)
    loads: list[LoadSpec] = Field(default_factory=list)
    bending: list[BendSpec] = Field(default_factory=list, description="struts that bend at interior nodes")
    contacts: list[ContactSpec] = Field(default_factory=list, description="crossing struts that bear on each other")
    membranes: list[MembraneSpec] = Field(default_factory=list,
                                          description="membrane triangles of tension-only fibre families")
    fibre_laws: list[FibreLawSpec] = Field(default_factory=list, description="the fibre families' laws")
    ground: bool = False
    self_weight: bool = False
    gravity: float = Field(default=GRAVITY, ge=0, le=1e4, allow_inf_nan=False, description="m/s^2")


def network_from_spec(spec: NetworkSpec) -> Network:
    """Assemble the arrays of a validated :class:`NetworkSpec`."""
    n = len(spec.nodes)
    fixed = np.zeros((n, 3), dtype=bool)
    for k, s in enumerate(spec.supports):
        if s.node >= n:
            raise NetworkError(f"supports[{k}].node", f"node index {s.node} is out of range 0..{n - 1}")
        fixed[s.node] |= np.array(s.fix, dtype=bool)
    loads = np.zeros((n, 3))
    for k, ld in enumerate(spec.loads):
        if ld.node >= n:
            raise NetworkError(f"loads[{k}].node", f"node index {ld.node} is out of range 0..{n - 1}")
        loads[ld.node] += np.array(ld.force)
    if not np.all(np.isfinite(loads)):
        raise NetworkError("loads", "must be finite")
    return build_network(
        nodes=spec.nodes,
        edges=[(mb.i, mb.j) for mb in spec.members],
        is_cable=[mb.kind == "cable" for mb in spec.members],
        rest_length=[mb.rest_length for mb in spec.members],
        ea=[mb.ea for mb in spec.members],
        fixed=fixed,
        loads=loads,
        member_mass=[mb.mass for mb in spec.members] if spec.self_weight else None,
        gravity=spec.gravity,
        ground=spec.ground,
        hinges=[b.nodes for b in spec.bending] if spec.bending else None,
        hinge_ei=[b.ei for b in spec.bending] if spec.bending else None,
        **_contact_arguments(spec),
        **_membrane_arguments(spec),
    )


def _membrane_arguments(spec: NetworkSpec) -> dict[str, Any]:
    """build_network's membrane arguments from the spec: families padded to the widest triangle's count
    (a padded family has no law); a law index out of range is a NetworkError naming it."""
    if not spec.membranes:
        return {}
    if not spec.fibre_laws:
        raise NetworkError("fibre_laws", "membranes need at least one fibre law")
    from core.engine.laws import make_fibre_laws

    try:
        laws = make_fibre_laws([(law.strain, law.tension) for law in spec.fibre_laws])
    except ValueError as exc:
        raise NetworkError("fibre_laws", str(exc)) from None
    width = max(len(m.fibres) for m in spec.membranes)
    count = len(spec.membranes)
    directions, table, weight = np.zeros((count, width, 2)), np.full((count, width), -1), np.zeros((count, width))
    directions[:, :, 0] = 1.0
    rest = np.zeros((count, 3, 2))
    for q, m in enumerate(spec.membranes):
        for node in m.nodes:
            if node >= len(spec.nodes):
                raise NetworkError(f"membranes[{q}].nodes",
                                   f"node index {node} is out of range 0..{len(spec.nodes) - 1}")
        rest[q] = np.array(m.rest) if m.rest is not None else np.array([spec.nodes[i][:2] for i in m.nodes])
        for k, f in enumerate(m.fibres):
            d = np.array(f.direction, float)
            norm = float(np.linalg.norm(d))
            if not norm > 0:
                raise NetworkError(f"membranes[{q}].fibres[{k}].direction", "must not be zero")
            if f.law >= len(spec.fibre_laws):
                raise NetworkError(f"membranes[{q}].fibres[{k}].law", f"must be in 0..{len(spec.fibre_laws) - 1}")
            directions[q, k], table[q, k], weight[q, k] = d / norm, f.law, f.weight
    return dict(membranes=[m.nodes for m in spec.membranes], membrane_rest=rest, membrane_directions=directions,
                membrane_laws=laws, membrane_table=table, membrane_weight=weight)


def _contact_arguments(spec: NetworkSpec) -> dict[str, Any]:
    if not spec.contacts:
        return {}
    given = [c.stiffness for c in spec.contacts]
    if any(k is not None for k in given) and not all(k is not None for k in given):
        raise NetworkError("contacts", "give a stiffness for every contact or for none")
    return dict(contacts=[(*c.first, *c.second) for c in spec.contacts], contact_gap=[c.gap for c in spec.contacts],
                contact_side=[c.side for c in spec.contacts],
                contact_stiffness=given if given[0] is not None else None)
