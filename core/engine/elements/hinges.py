"""Struts that bend: the discrete elastic rod's bending energy at a strut's interior nodes, vectorized.

A strut made of the members a-b and b-c (a node at b: a crossing, a load point) stores
``E = k (1 - cos theta)`` with ``theta`` the angle between ``u = x_b - x_a`` and ``v = x_c - x_b``
and ``k = 2 EI / (L0_ab + L0_bc)``. For small angles this is ``EI theta^2 / (2 l)`` with ``l`` the
mean segment length: a beam's ``EI kappa^2 / 2`` over the node's share of the strut, with the
discrete curvature ``kappa = theta / l`` (Bergou et al. 2008, "Discrete elastic rods"). A simply
supported strut in n segments deflects ``P L^3 / (48 EI) (1 + 2 / n^2)`` under a mid-span load and
buckles at Euler's ``pi^2 EI / L^2`` as n grows (tests/unit/engine/test_bending.py). The bending
moment at b is ``dE/dtheta = k sin(theta)``.

The vectorized functions are the reference twins (reports, tests); the compiled ones below are what
the relaxation (:func:`relax_forces`) and Newton's tangent (:func:`hinge_kernel`) run.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.elements.common import scatter
from core.engine.jit import njit
from core.engine.network import Network
from core.types import FloatArray, FloatNx3, IntArray

__all__ = ["PAIRS", "Hinges", "bundle", "forces", "hinge_angles", "hinge_forces", "hinge_kernel", "hinge_moments",
           "relax_forces"]

PAIRS = ((0, 1), (1, 2), (0, 2))
"""The node pairs of a row (a, b, c) that the hinge couples in the tangent."""


class Hinges(NamedTuple):
    """The compiled kernels' view of a network's hinges."""

    nodes: IntArray
    """(H, 3) node rows a, b, c."""
    stiffness: FloatArray
    """(H,) k, N m."""


def bundle(net: Network) -> Hinges:
    return Hinges(net.hinges, net.hinge_stiffness)


def forces(x: FloatNx3, data: Hinges) -> tuple[FloatNx3, float]:
    """The reference twin's (nodal forces N, energy J)."""
    return hinge_forces(x, data.nodes, data.stiffness)


def _cosines(x: FloatNx3, hinges: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    u = x[hinges[:, 1]] - x[hinges[:, 0]]
    v = x[hinges[:, 2]] - x[hinges[:, 1]]
    a = np.linalg.norm(u, axis=1)
    b = np.linalg.norm(v, axis=1)
    c = np.clip(np.einsum("ij,ij->i", u, v) / (a * b), -1.0, 1.0)
    return u, v, a, b, c


def hinge_angles(x: FloatNx3, hinges: IntArray) -> FloatArray:
    """The angle theta (rad) at each hinge: 0 for a straight strut."""
    if not len(hinges):
        return np.zeros(0)
    return np.arccos(_cosines(x, hinges)[4])


def hinge_moments(x: FloatNx3, hinges: IntArray, stiffness: FloatArray) -> FloatArray:
    """The bending moment (N m) at each hinge, ``k sin(theta)``."""
    return stiffness * np.sin(hinge_angles(x, hinges))


def hinge_forces(x: FloatNx3, hinges: IntArray, stiffness: FloatArray) -> tuple[FloatNx3, float]:
    """(nodal forces N, energy J) of the hinges at ``x``: the forces are ``-grad E``."""
    forces = np.zeros_like(x)
    if not len(hinges):
        return forces, 0.0
    u, v, a, b, c = _cosines(x, hinges)
    ab = (a * b)[:, None]
    gu = v / ab - c[:, None] * u / (a * a)[:, None]
    gv = u / ab - c[:, None] * v / (b * b)[:, None]
    k = stiffness[:, None]
    for col, f in ((0, -k * gu), (1, k * (gu - gv)), (2, k * gv)):
        for axis in range(3):
            forces[:, axis] += np.bincount(hinges[:, col], weights=f[:, axis], minlength=x.shape[0])
    return forces, float(np.sum(stiffness * (1.0 - c)))


@njit(nogil=True, inline="always", error_model="numpy")
def relax_forces(x, data, r, s):  # pragma: no cover - compiled
    """The hinges' forces into ``r`` and their stiffness bounds into ``s``, for the relaxation. The bound
    ``6 k (1/|u| + 1/|v|)^2`` on every axis of the three nodes is at least the Gershgorin row sum of the
    hinge's tangent (checked in the tests)."""
    hi = data.nodes
    hk = data.stiffness
    for h in range(hi.shape[0]):
        ia = hi[h, 0]
        ib = hi[h, 1]
        ic = hi[h, 2]
        u0 = x[ib, 0] - x[ia, 0]
        u1 = x[ib, 1] - x[ia, 1]
        u2 = x[ib, 2] - x[ia, 2]
        v0 = x[ic, 0] - x[ib, 0]
        v1 = x[ic, 1] - x[ib, 1]
        v2 = x[ic, 2] - x[ib, 2]
        a = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        b = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if a <= 0.0 or b <= 0.0:
            continue
        iab = 1.0 / (a * b)
        c = (u0 * v0 + u1 * v1 + u2 * v2) * iab
        ca = c / (a * a)
        cb = c / (b * b)
        k = hk[h]
        gu0 = v0 * iab - ca * u0
        gu1 = v1 * iab - ca * u1
        gu2 = v2 * iab - ca * u2
        gv0 = u0 * iab - cb * v0
        gv1 = u1 * iab - cb * v1
        gv2 = u2 * iab - cb * v2
        r[ia, 0] -= k * gu0
        r[ia, 1] -= k * gu1
        r[ia, 2] -= k * gu2
        r[ib, 0] += k * (gu0 - gv0)
        r[ib, 1] += k * (gu1 - gv1)
        r[ib, 2] += k * (gu2 - gv2)
        r[ic, 0] += k * gv0
        r[ic, 1] += k * gv1
        r[ic, 2] += k * gv2
        w = 1.0 / a + 1.0 / b
        bound = 6.0 * k * w * w
        for p in range(3):
            s[ia, p] += bound
            s[ib, p] += bound
            s[ic, p] += bound


@njit(nogil=True, error_model="numpy")
def hinge_kernel(x, data, pos, r, tangent, with_tangent):  # noqa: C901  # pragma: no cover - compiled
    """The hinges' forces into ``r`` and (``with_tangent``) their tangent into ``tangent`` (data positions
    ``pos``, see :func:`core.engine.elements.common.scatter`); returns their energy. The Hessian of
    ``k (1 - cos theta)``: in (u, v) = (x_b - x_a, x_c - x_b), with a = |u|, b = |v|, p = u.v,
    c = p / (a b),

        d2c/du2  = -(v u^T + u v^T) / (a^3 b) - p I / (a^3 b) + 3 p u u^T / (a^5 b)
        d2c/dudv = I / (a b) - v v^T / (a b^3) - u u^T / (a^3 b) + p u v^T / (a^3 b^3)

    (d2c/dv2 likewise), mapped to the nodes by x_a -> -u, x_b -> u - v, x_c -> v."""
    hi = data.nodes
    hk = data.stiffness
    energy = 0.0
    huu = np.empty((3, 3))
    huv = np.empty((3, 3))
    hvv = np.empty((3, 3))
    block = np.empty((9, 9))
    u = np.empty(3)
    v = np.empty(3)
    for h in range(hi.shape[0]):
        ia = hi[h, 0]
        ib = hi[h, 1]
        ic = hi[h, 2]
        for p in range(3):
            u[p] = x[ib, p] - x[ia, p]
            v[p] = x[ic, p] - x[ib, p]
        a = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        b = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if a <= 0.0 or b <= 0.0:
            continue
        pp = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
        c = pp / (a * b)
        k = hk[h]
        energy += k * (1.0 - c)
        for p in range(3):
            gu = v[p] / (a * b) - c * u[p] / (a * a)
            gv = u[p] / (a * b) - c * v[p] / (b * b)
            r[ia, p] -= k * gu
            r[ib, p] += k * (gu - gv)
            r[ic, p] += k * gv
        if not with_tangent:
            continue
        a3b = a * a * a * b
        ab3 = a * b * b * b
        for p in range(3):
            for q in range(3):
                eye = 1.0 if p == q else 0.0
                huu[p, q] = (-(v[p] * u[q] + u[p] * v[q]) - pp * eye) / a3b + 3.0 * pp * u[p] * u[q] / (a3b * a * a)
                hvv[p, q] = (-(u[p] * v[q] + v[p] * u[q]) - pp * eye) / ab3 + 3.0 * pp * v[p] * v[q] / (ab3 * b * b)
                huv[p, q] = (eye / (a * b) - v[p] * v[q] / ab3 - u[p] * u[q] / a3b
                             + pp * u[p] * v[q] / (a3b * b * b))
        # node blocks of -k d2c: (a,a), (b,b), (c,c), then (a,b), (b,c), (a,c) and their transposes
        for p in range(3):
            for q in range(3):
                block[p, q] = -k * huu[p, q]
                block[3 + p, 3 + q] = -k * (huu[p, q] - huv[p, q] - huv[q, p] + hvv[p, q])
                block[6 + p, 6 + q] = -k * hvv[p, q]
                ab = -k * (huv[p, q] - huu[p, q])
                bc = -k * (huv[p, q] - hvv[p, q])
                ac = k * huv[p, q]
                block[p, 3 + q] = ab
                block[3 + q, p] = ab
                block[3 + p, 6 + q] = bc
                block[6 + q, 3 + p] = bc
                block[p, 6 + q] = ac
                block[6 + q, p] = ac
        scatter(tangent, pos, h, block)
    return energy
