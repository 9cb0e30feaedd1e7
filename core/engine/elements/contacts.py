"""Crossing struts that bear on each other: a one-sided contact along their common normal.

A contact joins two bent struts at their crossing nodes: the first strut's ``a`` (between its
ends ``a0`` and ``a1``) and the second's ``b`` (between ``b0`` and ``b1``). Their axes must stay
at least ``d`` apart (the two tubes' radii, plus whatever lies between) along the common normal
of the two struts,

    n = (u x w) / |u x w|,  u = x_a1 - x_a0,  w = x_b1 - x_b0,

with the first strut on the side ``s n`` (``s = +-1``, fixed when the network is built from the
side the first strut must lie on). The gap is

    g = s n . (x_a - x_b) - d >= 0.

Along the common normal, not along ``x_a - x_b``: a node-to-node compression link of length d
would add a lateral stiffness ``-C / d`` that a real contact of two crossing tubes does not have
(they slide on each other; the contact point moves along both axes). With the normal taken from
the struts' directions, sliding is free and only approach is resisted.

How each solver holds it: relaxation treats an active contact as a reaction (the part of the
residual that pushes the pair together is taken out, and a pair that overlaps is moved apart,
like the ground); Newton, the stability check and the reported state use a penalty
``E = k g^2 / 2`` while ``g < 0``, with ``k`` far stiffer than the struts (the overlap at a
contact force F is ``F / k``, a hundredth of the struts' own axial shortening under F). The
contact force is ``k max(0, -g)``.

The gradient of g: ``dg/dx_a = s n``, ``dg/dx_b = -s n``, ``dg/du = s w x p`` and
``dg/dw = s p x u`` with ``p = (I - n n^T)(x_a - x_b) / |u x w|``. The compiled twin below is
shared by the relaxation and the tangent kernels; the vectorized functions are the reference twins.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.elements.common import FD_STEP, MASS_SAFETY, fd_hessian, scatter
from core.engine.jit import njit
from core.engine.network import Network
from core.types import BoolArray, FloatArray, FloatNx3, IntArray

__all__ = ["PAIRS", "Contacts", "bundle", "contact_forces", "contact_gaps", "contact_gradient", "contact_kernel",
           "forces", "gap_gradient", "held_of", "relax_forces", "relax_react",
           "stick_forces", "stick_of"]

PAIRS = tuple((p, q) for p in range(6) for q in range(p + 1, 6))
"""The node pairs of a row that the contact couples in the tangent: all of them."""
CONTACT_TOUCH = 1e-9
"""A contact counts as touching in the relaxation (its reaction is taken) while its gap is below this
share of d."""

CONTACT_HOLD = 1e-6
"""A contact whose gap is below this share of d is held in Newton's tangent (and the stability
check), pressed or not."""
CONTACT_SLOTS = ("a0", "a", "a1", "b0", "b", "b1")
"""The six nodes of a contact row, in order."""


class Contacts(NamedTuple):
    """The compiled kernels' view of a network's contacts."""

    nodes: IntArray
    """(C, 6) node rows a0, a, a1, b0, b, b1."""
    gap: FloatArray
    """(C,) least distance d of the two axes, m."""
    sign: FloatArray
    """(C,) +-1, the first strut's side."""
    stiffness: FloatArray
    """(C,) penalty stiffness, N/m."""
    held: BoolArray
    """(C,) held closed both ways (an active set's closed contacts): the penalty acts on either side of g = 0."""
    stick: FloatArray
    """(C,) tangential stiffness of a held contact, N/m (0: frictionless): the penalty ``k_t |P delta|^2 / 2`` on
    its nodes' offset across the normal, ``P delta = (I - n n^T)(x_a - x_b)`` (stuck where they were set)."""


def held_of(net: Network) -> BoolArray:
    """(C,) which of ``net``'s contacts are held closed both ways."""
    return np.zeros(len(net.contacts), dtype=np.bool_) if net.contact_held is None else net.contact_held


def stick_of(net: Network) -> FloatArray:
    """(C,) the tangential stiffness of ``net``'s contacts, N/m (0: frictionless)."""
    return np.zeros(len(net.contacts)) if net.contact_stick is None else net.contact_stick


def bundle(net: Network) -> Contacts:
    return Contacts(net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness, held_of(net),
                    stick_of(net))


def forces(x: FloatNx3, data: Contacts) -> tuple[FloatNx3, float]:
    """The reference twin's (nodal forces N, energy J) of the penalty and the stuck contacts' tangential springs."""
    out, _, energy = contact_forces(x, data.nodes, data.gap, data.sign, data.stiffness, data.held)
    stuck, tangential = stick_forces(x, data)
    return out + stuck, energy + float(np.sum(0.5 * tangential**2 / np.where(data.stick > 0, data.stick, 1.0)))


def stick_forces(x: FloatNx3, data: Contacts) -> tuple[FloatNx3, FloatArray]:
    """(nodal forces N, each contact's tangential force N (C,)) of the held contacts' tangential springs: the
    force ``k_t |P delta|`` that holds the two struts from sliding on each other (friction, stuck)."""
    out = np.zeros_like(x)
    on = data.held & (data.stick > 0.0) if len(data.nodes) else np.zeros(0, bool)
    if not on.any():
        return out, np.zeros(len(data.nodes))
    c = data.nodes
    g, grad = contact_gradient(x, c, data.gap, data.sign)
    delta = x[c[:, 1]] - x[c[:, 4]]
    # grad of |P delta|^2 / 2: P delta at a, -P delta at b, and the normal's turning through (g + d) grad g
    gh = -(g + data.gap)[:, None, None] * grad
    gh[:, 1] += delta
    gh[:, 4] -= delta
    tangential = data.stick * np.linalg.norm(delta - np.einsum("ij,ij->i", delta, grad[:, 1])[:, None] * grad[:, 1],
                                             axis=1)
    k = np.where(on, data.stick, 0.0)
    for j in range(6):
        for axis in range(3):
            out[:, axis] -= np.bincount(c[:, j], weights=k * gh[:, j, axis], minlength=x.shape[0])
    return out, np.where(on, tangential, 0.0)


def contact_gradient(x: FloatNx3, contacts: IntArray, gap: FloatArray, sign: FloatArray
                     ) -> tuple[FloatArray, FloatArray]:
    """(gaps g (C,), gradients (C, 6, 3) over the rows' nodes) at ``x``, vectorized."""
    a0, a, a1, b0, b, b1 = (x[contacts[:, k]] for k in range(6))
    u, w = a1 - a0, b1 - b0
    c = np.cross(u, w)
    cn = np.linalg.norm(c, axis=1)
    n = c / cn[:, None]
    delta = a - b
    nd = np.einsum("ij,ij->i", n, delta)
    g = sign * nd - gap
    p = (delta - nd[:, None] * n) / cn[:, None]
    du = sign[:, None] * np.cross(w, p)
    dw = sign[:, None] * np.cross(p, u)
    sn = sign[:, None] * n
    grad = np.stack([-du, sn, du, -dw, -sn, dw], axis=1)
    return g, grad


def contact_gaps(x: FloatNx3, contacts: IntArray, gap: FloatArray, sign: FloatArray) -> FloatArray:
    """The gap g (m) of each contact at ``x``: negative where the struts overlap."""
    if not len(contacts):
        return np.zeros(0)
    return contact_gradient(x, contacts, gap, sign)[0]


def contact_forces(x: FloatNx3, contacts: IntArray, gap: FloatArray, sign: FloatArray, stiffness: FloatArray,
                   held: BoolArray | None = None) -> tuple[FloatNx3, FloatArray, float]:
    """(nodal forces N, contact forces N (C,), energy J) of the penalty at ``x``; a contact ``held`` closed
    may pull (a negative force: the active set releases it)."""
    forces = np.zeros_like(x)
    if not len(contacts):
        return forces, np.zeros(0), 0.0
    g, grad = contact_gradient(x, contacts, gap, sign)
    lam = stiffness * (np.where(held, -g, np.maximum(-g, 0.0)) if held is not None else np.maximum(-g, 0.0))
    for k in range(6):
        for axis in range(3):
            forces[:, axis] += np.bincount(contacts[:, k], weights=lam * grad[:, k, axis], minlength=x.shape[0])
    return forces, lam, float(np.sum(0.5 * lam * lam / stiffness))


@njit(nogil=True, inline="always", error_model="numpy")
def gap_gradient(x, ci, q, d, s, grad):  # noqa: PLR0915  # pragma: no cover - compiled
    """The gap of contact row ``q`` at ``x``; its gradient (6, 3) into ``grad``."""
    a0 = ci[q, 0]
    a = ci[q, 1]
    a1 = ci[q, 2]
    b0 = ci[q, 3]
    b = ci[q, 4]
    b1 = ci[q, 5]
    u0 = x[a1, 0] - x[a0, 0]
    u1 = x[a1, 1] - x[a0, 1]
    u2 = x[a1, 2] - x[a0, 2]
    w0 = x[b1, 0] - x[b0, 0]
    w1 = x[b1, 1] - x[b0, 1]
    w2 = x[b1, 2] - x[b0, 2]
    c0 = u1 * w2 - u2 * w1
    c1 = u2 * w0 - u0 * w2
    c2 = u0 * w1 - u1 * w0
    cn = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    if cn <= 0.0:
        for k in range(6):
            for p in range(3):
                grad[k, p] = 0.0
        return np.inf
    n0 = c0 / cn
    n1 = c1 / cn
    n2 = c2 / cn
    e0 = x[a, 0] - x[b, 0]
    e1 = x[a, 1] - x[b, 1]
    e2 = x[a, 2] - x[b, 2]
    nd = n0 * e0 + n1 * e1 + n2 * e2
    p0 = (e0 - nd * n0) / cn
    p1 = (e1 - nd * n1) / cn
    p2 = (e2 - nd * n2) / cn
    # dg/du = s (w x p), dg/dw = s (p x u)
    du0 = s * (w1 * p2 - w2 * p1)
    du1 = s * (w2 * p0 - w0 * p2)
    du2 = s * (w0 * p1 - w1 * p0)
    dw0 = s * (p1 * u2 - p2 * u1)
    dw1 = s * (p2 * u0 - p0 * u2)
    dw2 = s * (p0 * u1 - p1 * u0)
    grad[0, 0] = -du0
    grad[0, 1] = -du1
    grad[0, 2] = -du2
    grad[1, 0] = s * n0
    grad[1, 1] = s * n1
    grad[1, 2] = s * n2
    grad[2, 0] = du0
    grad[2, 1] = du1
    grad[2, 2] = du2
    grad[3, 0] = -dw0
    grad[3, 1] = -dw1
    grad[3, 2] = -dw2
    grad[4, 0] = -s * n0
    grad[4, 1] = -s * n1
    grad[4, 2] = -s * n2
    grad[5, 0] = dw0
    grad[5, 1] = dw1
    grad[5, 2] = dw2
    return s * nd - d


@njit(nogil=True, inline="always", error_model="numpy")
def _gradient(x, data, q, grad):  # pragma: no cover - compiled
    gap_gradient(x, data.nodes, q, data.gap[q], data.sign[q], grad)


@njit(nogil=True, error_model="numpy")
def _stick_gradient(x, data, q, out):  # pragma: no cover - compiled
    """The gradient (6, 3) of ``h = |P delta|^2 / 2`` of contact row ``q`` into ``out``; returns h."""
    ci = data.nodes
    g = gap_gradient(x, ci, q, data.gap[q], data.sign[q], out)
    w = g + data.gap[q]  # s n . delta
    for k in range(6):
        for p in range(3):
            out[k, p] = -w * out[k, p]
    h = 0.0
    for p in range(3):
        e = x[ci[q, 1], p] - x[ci[q, 4], p]
        out[1, p] += e
        out[4, p] -= e
        h += e * e
    return 0.5 * (h - w * w)


@njit(nogil=True, error_model="numpy")
def _mass_floor(s):  # pragma: no cover - compiled
    """The relaxation's smallest mass, as its integration step sets it."""
    smax = 0.0
    for a in range(s.shape[0]):
        for c in range(3):
            if s[a, c] > smax:
                smax = s[a, c]
    return 1e-9 * smax if smax > 0.0 else 1.0


@njit(nogil=True, error_model="numpy")
def _masses(x, s, free, ground, ci, q, mfloor, minv):  # pragma: no cover - compiled
    """The inverse masses (6, 3) of contact row ``q``'s nodes, 0 on held dofs: supported ones, and
    the vertical of a node on the ground (the ground holds it there; a crossing resting on the floor
    that shared its reaction between the floor and the strut above had the two take turns, and the
    relaxation stalled)."""
    for k in range(6):
        node = ci[q, k]
        for p in range(3):
            ma = 0.5 * MASS_SAFETY * s[node, p]
            held = not free[node, p] or (ground and p == 2 and x[node, 2] <= 0.0)
            minv[k, p] = 0.0 if held else 1.0 / (ma if ma > mfloor else mfloor)


@njit(nogil=True, error_model="numpy")
def relax_forces(x, data, r, s):  # pragma: no cover - compiled
    """The held contacts' tangential springs in the relaxation: forces into ``r``, their stiffness bound into ``s``
    (Gershgorin rows of ``k_t (I - n n^T)`` across the two nodes, and the normal's turning at the struts' ends)."""
    ci = data.nodes
    grad = np.empty((6, 3))
    for q in range(ci.shape[0]):
        kt = data.stick[q]
        if not (data.held[q] and kt > 0.0):
            continue
        h = _stick_gradient(x, data, q, grad)
        span = 1e300
        for j in (0, 3):
            length = 0.0
            for p in range(3):
                du = x[ci[q, j + 2], p] - x[ci[q, j], p]
                length += du * du
            if length < span:
                span = length
        w = data.gap[q] * data.gap[q] + 2.0 * h
        for k in range(6):
            node = ci[q, k]
            bound = 6.0 * kt if k in (1, 4) else 6.0 * kt * w / span
            for p in range(3):
                r[node, p] -= kt * grad[k, p]
                s[node, p] += bound


@njit(nogil=True, error_model="numpy")
def relax_react(x, v, r, s, free, ground, data, project):  # noqa: C901  # pragma: no cover - compiled
    """Crossing struts in the relaxation, held like the ground.

    ``project`` False: a touching contact's reaction ``lambda grad g`` is added to ``r``, with
    ``lambda >= 0`` the least that keeps the next velocity step from pushing the pair together
    (mass-weighted). True: an overlapping pair is moved apart along ``M^-1 grad g`` by one
    linearized step onto g = 0, and its approach velocity is removed."""
    ci = data.nodes
    cd = data.gap
    cs = data.sign
    grad = np.empty((6, 3))
    minv = np.empty((6, 3))
    mfloor = -1.0
    for q in range(ci.shape[0]):
        g = gap_gradient(x, ci, q, cd[q], cs[q], grad)
        both = data.held[q]
        if not np.isfinite(g) or (g >= CONTACT_TOUCH * abs(cd[q]) and not both):
            continue
        if mfloor < 0.0:
            mfloor = _mass_floor(s)
        _masses(x, s, free, ground, ci, q, mfloor, minv)
        gmg = 0.0
        push = 0.0
        vel = 0.0
        for k in range(6):
            node = ci[q, k]
            for p in range(3):
                gmg += grad[k, p] * grad[k, p] * minv[k, p]
                push += grad[k, p] * minv[k, p] * r[node, p]
                vel += grad[k, p] * v[node, p]
        if gmg <= 0.0:
            continue
        if not project:
            lam = -push / gmg
            if lam > 0.0 or both:
                for k in range(6):
                    node = ci[q, k]
                    for p in range(3):
                        r[node, p] += lam * grad[k, p]
            continue
        if g < 0.0 or (both and g > 0.0):
            step = -g / gmg
            back = vel / gmg if (vel < 0.0 or both) else 0.0
            for k in range(6):
                node = ci[q, k]
                for p in range(3):
                    x[node, p] += step * minv[k, p] * grad[k, p]
                    v[node, p] -= back * minv[k, p] * grad[k, p]


@njit(nogil=True, error_model="numpy")
def contact_kernel(x, data, pos, r, tangent, with_tangent):  # noqa: C901  # pragma: no cover - compiled
    """The contacts' penalty ``k g^2 / 2`` (g < 0) into ``r`` (forces ``-k g grad g``) and
    (``with_tangent``) ``k (grad g grad g^T + g d2g)`` into ``tangent``; returns the energy. A contact
    that touches without pressing (0 <= g < CONTACT_HOLD d, where relaxation leaves it) is held in
    the tangent, so that Newton's first step does not pass the struts through each other; one ``held``
    closed is a spring both ways (its force may pull), and with a tangential stiffness also holds its nodes'
    offset across the normal (:func:`stick_forces`). ``d2g`` is the central difference of the exact gradient,
    an 18 x 18 block per active contact. ``x`` is perturbed and restored (pass a copy when another thread reads
    it)."""
    ci = data.nodes
    cd = data.gap
    cs = data.sign
    energy = 0.0
    grad = np.empty((6, 3))
    gp = np.empty((6, 3))
    gm = np.empty((6, 3))
    hess = np.empty((18, 18))
    stuck = np.empty((18, 18))
    for q in range(ci.shape[0]):
        g = gap_gradient(x, ci, q, cd[q], cs[q], grad)
        both = data.held[q]
        if not np.isfinite(g) or not (g < CONTACT_HOLD * abs(cd[q]) or both):
            continue
        if g > 0.0 and not both:
            g = 0.0  # touching, not pressed: no force, but held in the tangent
        k = data.stiffness[q]
        energy += 0.5 * k * g * g
        for a in range(6):
            node = ci[q, a]
            for p in range(3):
                r[node, p] -= k * g * grad[a, p]
        kt = data.stick[q] if both else 0.0
        if kt > 0.0:
            energy += kt * _stick_gradient(x, data, q, gp)
            for a in range(6):
                node = ci[q, a]
                for p in range(3):
                    r[node, p] -= kt * gp[a, p]
        if not with_tangent:
            continue
        span = 0.0
        for a in range(3):
            du = x[ci[q, 2], a] - x[ci[q, 0], a]
            dw = x[ci[q, 5], a] - x[ci[q, 3], a]
            span += du * du + dw * dw
        fd_hessian(_gradient, x, data, q, ci, FD_STEP * np.sqrt(span), gp, gm, hess)
        for a in range(6):
            for b in range(6):
                for p in range(3):
                    for c in range(3):
                        hess[3 * a + p, 3 * b + c] = k * (grad[a, p] * grad[b, c] + g * hess[3 * a + p, 3 * b + c])
        if kt > 0.0:
            fd_hessian(_stick_gradient, x, data, q, ci, FD_STEP * np.sqrt(span), gp, gm, stuck)
            for a in range(18):
                for b in range(18):
                    hess[a, b] += kt * stuck[a, b]
        scatter(tangent, pos, q, hess)
    return energy
