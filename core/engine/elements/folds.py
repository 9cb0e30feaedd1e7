"""A membrane that resists bending: the discrete-shell hinge across each interior edge of its mesh.

A fold joins the two triangles (a, b, c) and (a, b, d) that share the edge a-b, with c and d on
either side of it. With ``e = x_b - x_a``, ``f = x_c - x_a``, ``h = x_d - x_a`` the triangles'
normals are ``N1 = e x f`` and ``N2 = h x e`` (both the same way up when the two lie flat), and the
fold stores

    E = k (1 - n1 . n2),   n_i = N_i / |N_i|,

which is ``k theta^2 / 2`` for a small dihedral angle theta and zero in the flat state the knit is
made in (Grinspun, Hirani, Desbrun and Schroeder 2003, "Discrete shells"; Bridson, Marino and
Fedkiw 2003 for the same hinge in cloth). With ``k = B |e|^2 / (A1 + A2)`` (B the bending rigidity
per width, N m; A1, A2 the flat triangles' areas) an equilateral mesh bent to a cylinder of
curvature kappa, in any direction, stores ``B kappa^2 / 2`` per area, a plate's energy in the pure
bending that Kawabata's KES-FB2 measures B by (to 1.5 %); bent to a sphere it stores
``2 B kappa^2 / 3``, a plate of Poisson's ratio -1/3 (the hinge has no ratio of its own to set).
On Triangle's quality meshes (angles of 30 degrees or more) the cylinder's energy is 10-18 % high at
every mesh size, the hinge's known sensitivity to irregular meshes (``tests/unit/engine/test_folds.py``).

The gradient of ``c = n1 . n2``: with ``g1 = (I - n1 n1^T) n2 / |N1|`` and
``g2 = (I - n2 n2^T) n1 / |N2|``,

    dc/de = f x g1 + g2 x h,   dc/df = g1 x e,   dc/dh = e x g2,

and ``dc/dx_a = -(dc/de + dc/df + dc/dh)``. Newton's tangent takes the central difference of this
exact gradient (a 12 x 12 block a fold), as the contacts do.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.elements.common import FD_STEP, fd_hessian, scatter
from core.engine.jit import njit
from core.engine.network import Network
from core.types import FloatArray, FloatNx3, IntArray

__all__ = ["FOLD_MASS_FACTOR", "PAIRS", "Folds", "bundle", "fold_angles", "fold_forces", "fold_kernel",
           "fold_stiffness", "forces", "relax_forces"]

PAIRS = tuple((p, q) for p in range(4) for q in range(p + 1, 4))
"""The node pairs of a row (a, b, c, d) that the fold couples in the tangent: all of them."""

FOLD_MASS_FACTOR = 1.0
"""Relaxation's stiffness bound of a fold on each axis of its four nodes, ``FOLD_MASS_FACTOR k w^2``
with ``w = (1/h_c + 1/h_d) s``: h the wing nodes' distances from the edge, s the edge's length plus
each wing's farthest distance from its ends, over the edge's length. At least the Gershgorin row sum
of its tangent (twice it at worst over 3,000 random folds; checked in the tests)."""


class Folds(NamedTuple):
    """The compiled kernels' view of a network's folds."""

    nodes: IntArray
    """(F, 4) node rows a, b, c, d."""
    stiffness: FloatArray
    """(F,) k, N m."""


def bundle(net: Network) -> Folds:
    return Folds(net.folds, net.fold_stiffness)


def forces(x: FloatNx3, data: Folds) -> tuple[FloatNx3, float]:
    """The reference twin's (nodal forces N, energy J)."""
    return fold_forces(x, data.nodes, data.stiffness)


def fold_stiffness(xy: FloatArray, folds: IntArray, bending: float) -> FloatArray:
    """k = B |e|^2 / (A1 + A2) (N m) of each fold on the flat nodes ``xy`` (m), B in N m."""
    a, b, c, d = (xy[folds[:, k]] for k in range(4))
    e = b - a
    area = 0.5 * (np.abs(e[:, 0] * (c - a)[:, 1] - e[:, 1] * (c - a)[:, 0])
                  + np.abs(e[:, 0] * (d - a)[:, 1] - e[:, 1] * (d - a)[:, 0]))
    return bending * np.einsum("ij,ij->i", e, e) / area


def _normals(x: FloatNx3, folds: IntArray) -> tuple[FloatArray, ...]:
    a, b, c, d = (x[folds[:, k]] for k in range(4))
    e, f, h = b - a, c - a, d - a
    n1, n2 = np.cross(e, f), np.cross(h, e)
    l1, l2 = np.linalg.norm(n1, axis=1), np.linalg.norm(n2, axis=1)
    return e, f, h, n1 / l1[:, None], n2 / l2[:, None], l1, l2


def fold_angles(x: FloatNx3, folds: IntArray) -> FloatArray:
    """The dihedral angle (rad) across each fold's edge: 0 where its two triangles lie flat."""
    if not len(folds):
        return np.zeros(0)
    _, _, _, n1, n2, _, _ = _normals(x, folds)
    return np.arccos(np.clip(np.einsum("ij,ij->i", n1, n2), -1.0, 1.0))


def fold_forces(x: FloatNx3, folds: IntArray, stiffness: FloatArray) -> tuple[FloatNx3, float]:
    """(nodal forces N, energy J) of the folds at ``x``: the forces are ``-grad E``."""
    forces = np.zeros_like(x)
    if not len(folds):
        return forces, 0.0
    e, f, h, n1, n2, l1, l2 = _normals(x, folds)
    c = np.einsum("ij,ij->i", n1, n2)
    g1 = (n2 - c[:, None] * n1) / l1[:, None]
    g2 = (n1 - c[:, None] * n2) / l2[:, None]
    de = np.cross(f, g1) + np.cross(g2, h)
    df = np.cross(g1, e)
    dh = np.cross(e, g2)
    k = stiffness[:, None]
    for col, g in ((0, -(de + df + dh)), (1, de), (2, df), (3, dh)):
        for axis in range(3):
            forces[:, axis] += np.bincount(folds[:, col], weights=(k * g)[:, axis], minlength=x.shape[0])
    return forces, float(np.sum(stiffness * (1.0 - c)))


@njit(nogil=True, inline="always", error_model="numpy")
def fold_gradient(x, fi, q, grad):  # noqa: PLR0915  # pragma: no cover - compiled
    """``c = n1 . n2`` of fold ``q`` at ``x``; its gradient (4, 3) over the fold's nodes into
    ``grad``; returns (c, w) with w the relaxation bound's factor (see FOLD_MASS_FACTOR)."""
    ia = fi[q, 0]
    ib = fi[q, 1]
    ic = fi[q, 2]
    idd = fi[q, 3]
    e0 = x[ib, 0] - x[ia, 0]
    e1 = x[ib, 1] - x[ia, 1]
    e2 = x[ib, 2] - x[ia, 2]
    f0 = x[ic, 0] - x[ia, 0]
    f1 = x[ic, 1] - x[ia, 1]
    f2 = x[ic, 2] - x[ia, 2]
    h0 = x[idd, 0] - x[ia, 0]
    h1 = x[idd, 1] - x[ia, 1]
    h2 = x[idd, 2] - x[ia, 2]
    # N1 = e x f, N2 = h x e
    a0 = e1 * f2 - e2 * f1
    a1 = e2 * f0 - e0 * f2
    a2 = e0 * f1 - e1 * f0
    b0 = h1 * e2 - h2 * e1
    b1 = h2 * e0 - h0 * e2
    b2 = h0 * e1 - h1 * e0
    l1 = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    l2 = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    le = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    if l1 <= 0.0 or l2 <= 0.0 or le <= 0.0:
        for k in range(4):
            for p in range(3):
                grad[k, p] = 0.0
        return 1.0, 0.0
    a0 /= l1
    a1 /= l1
    a2 /= l1
    b0 /= l2
    b1 /= l2
    b2 /= l2
    c = a0 * b0 + a1 * b1 + a2 * b2
    g10 = (b0 - c * a0) / l1
    g11 = (b1 - c * a1) / l1
    g12 = (b2 - c * a2) / l1
    g20 = (a0 - c * b0) / l2
    g21 = (a1 - c * b1) / l2
    g22 = (a2 - c * b2) / l2
    # dc/de = f x g1 + g2 x h
    de0 = (f1 * g12 - f2 * g11) + (g21 * h2 - g22 * h1)
    de1 = (f2 * g10 - f0 * g12) + (g22 * h0 - g20 * h2)
    de2 = (f0 * g11 - f1 * g10) + (g20 * h1 - g21 * h0)
    # dc/df = g1 x e, dc/dh = e x g2
    df0 = g11 * e2 - g12 * e1
    df1 = g12 * e0 - g10 * e2
    df2 = g10 * e1 - g11 * e0
    dh0 = e1 * g22 - e2 * g21
    dh1 = e2 * g20 - e0 * g22
    dh2 = e0 * g21 - e1 * g20
    grad[0, 0] = -(de0 + df0 + dh0)
    grad[0, 1] = -(de1 + df1 + dh1)
    grad[0, 2] = -(de2 + df2 + dh2)
    grad[1, 0] = de0
    grad[1, 1] = de1
    grad[1, 2] = de2
    grad[2, 0] = df0
    grad[2, 1] = df1
    grad[2, 2] = df2
    grad[3, 0] = dh0
    grad[3, 1] = dh1
    grad[3, 2] = dh2
    fa = np.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    fb = np.sqrt((f0 - e0) ** 2 + (f1 - e1) ** 2 + (f2 - e2) ** 2)
    ha = np.sqrt(h0 * h0 + h1 * h1 + h2 * h2)
    hb = np.sqrt((h0 - e0) ** 2 + (h1 - e1) ** 2 + (h2 - e2) ** 2)
    span = (le + max(fa, fb) + max(ha, hb)) / le
    return c, (le / l1 + le / l2) * span


@njit(nogil=True, inline="always", error_model="numpy")
def _gradient(x, data, q, grad):  # pragma: no cover - compiled
    fold_gradient(x, data.nodes, q, grad)


@njit(nogil=True, inline="always", error_model="numpy")
def relax_forces(x, data, r, s):  # pragma: no cover - compiled
    """The folds' forces into ``r`` and their stiffness bounds into ``s``, for the relaxation."""
    fi = data.nodes
    grad = np.empty((4, 3))
    for q in range(fi.shape[0]):
        _, w = fold_gradient(x, fi, q, grad)
        k = data.stiffness[q]
        bound = FOLD_MASS_FACTOR * k * w * w
        for a in range(4):
            node = fi[q, a]
            for p in range(3):
                r[node, p] += k * grad[a, p]
                s[node, p] += bound


@njit(nogil=True, error_model="numpy")
def fold_kernel(x, data, pos, r, tangent, with_tangent):  # pragma: no cover - compiled
    """The folds' forces ``k grad c`` into ``r`` and (``with_tangent``) their tangent ``-k d2c`` into
    ``tangent``; returns their energy ``k (1 - c)``. ``d2c`` is the central difference of the exact
    gradient, a 12 x 12 block a fold. ``x`` is perturbed and restored."""
    fi = data.nodes
    energy = 0.0
    grad = np.empty((4, 3))
    gp = np.empty((4, 3))
    gm = np.empty((4, 3))
    hess = np.empty((12, 12))
    for q in range(fi.shape[0]):
        c, _ = fold_gradient(x, fi, q, grad)
        k = data.stiffness[q]
        energy += k * (1.0 - c)
        for a in range(4):
            node = fi[q, a]
            for p in range(3):
                r[node, p] += k * grad[a, p]
        if not with_tangent or k == 0.0:
            continue
        span = 0.0
        for a in range(3):
            d = x[fi[q, 1], a] - x[fi[q, 0], a]
            span += d * d
        fd_hessian(_gradient, x, data, q, fi, FD_STEP * np.sqrt(span), gp, gm, hess)
        for i in range(12):
            for j in range(12):
                hess[i, j] = -(k * hess[i, j])
        scatter(tangent, pos, q, hess)
    return energy
