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
shared by the relaxation and the tangent kernels.
"""

from __future__ import annotations

import numpy as np

from core.engine.jit import njit
from core.types import FloatArray, FloatNx3, IntArray

__all__ = ["contact_forces", "contact_gaps", "contact_gradient"]

CONTACT_HOLD = 1e-6
"""A contact whose gap is below this share of d is held in Newton's tangent (and the stability
check), pressed or not."""
CONTACT_SLOTS = ("a0", "a", "a1", "b0", "b", "b1")
"""The six nodes of a contact row, in order."""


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


def contact_forces(x: FloatNx3, contacts: IntArray, gap: FloatArray, sign: FloatArray, stiffness: FloatArray
                   ) -> tuple[FloatNx3, FloatArray, float]:
    """(nodal forces N, contact forces N (C,), energy J) of the penalty at ``x``."""
    forces = np.zeros_like(x)
    if not len(contacts):
        return forces, np.zeros(0), 0.0
    g, grad = contact_gradient(x, contacts, gap, sign)
    lam = stiffness * np.maximum(-g, 0.0)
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
