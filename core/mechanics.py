"""Member forces, nodal residuals and the tangent stiffness, vectorized.

Shared by the Newton polish, the stability check and the tests' independent
checks are *not* built on this module (they recompute from scratch).
Sign convention: member force ``T`` is positive in tension; the residual is the
out-of-balance force on each node, ``R = loads + sum of member pulls``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.network import Network
from core.types import FloatArray, FloatM, FloatNx3

__all__ = ["member_state", "residual", "tangent_stiffness", "rigid_body_modes"]


def member_state(net: Network, x: FloatNx3) -> tuple[FloatArray, FloatM, FloatM]:
    """Member vectors ``d = x_j - x_i``, lengths ``L`` and forces ``T`` (N).

    A cable shorter than its rest length is slack and carries exactly zero.
    """
    d = x[net.edges[:, 1]] - x[net.edges[:, 0]]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    force = net.ea * (length - net.rest_length) / net.rest_length
    force = np.where(net.is_cable & (force < 0.0), 0.0, force)
    return d, length, force


def residual(net: Network, x: FloatNx3) -> tuple[FloatNx3, FloatM, FloatM]:
    """Out-of-balance nodal forces (N) at positions ``x``, with member lengths and forces."""
    d, length, force = member_state(net, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        pull = d * (force / np.where(length > 0.0, length, np.inf))[:, None]
    n = net.n_nodes
    r = net.loads.copy()
    for axis in range(3):
        r[:, axis] += np.bincount(net.edges[:, 0], weights=pull[:, axis], minlength=n)
        r[:, axis] -= np.bincount(net.edges[:, 1], weights=pull[:, axis], minlength=n)
    return r, length, force


def tangent_stiffness(net: Network, x: FloatNx3, dof_index: np.ndarray) -> sp.csc_matrix:
    """Tangent stiffness ``K = -dR/dx`` over the active degrees of freedom.

    ``dof_index`` maps each of the ``3N`` coordinates to its row in the reduced
    system, or -1 where it is held (support or ground contact). Each member adds
    ``(EA/L0) b b^T + (T/L)(I - b b^T)``; a slack cable adds nothing.
    """
    d, length, force = member_state(net, x)
    safe = np.where(length > 0.0, length, 1.0)
    b = d / safe[:, None]
    k_axial = np.where(net.is_cable & (length < net.rest_length), 0.0, net.ea / net.rest_length)
    k_geo = force / safe
    block = (k_axial - k_geo)[:, None, None] * (b[:, :, None] * b[:, None, :])
    block += k_geo[:, None, None] * np.eye(3)[None, :, :]
    i3 = 3 * net.edges[:, 0][:, None] + np.arange(3)[None, :]
    j3 = 3 * net.edges[:, 1][:, None] + np.arange(3)[None, :]
    ri = dof_index[i3]
    rj = dof_index[j3]
    rows = []
    cols = []
    vals = []
    for ra, rb, sign in ((ri, ri, 1.0), (rj, rj, 1.0), (ri, rj, -1.0), (rj, ri, -1.0)):
        rr = np.broadcast_to(ra[:, :, None], block.shape)
        cc = np.broadcast_to(rb[:, None, :], block.shape)
        keep = (rr >= 0) & (cc >= 0)
        rows.append(rr[keep])
        cols.append(cc[keep])
        vals.append(sign * block[keep])
    size = int(dof_index.max(initial=-1)) + 1
    return sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(size, size)
    )


def rigid_body_modes(x: FloatNx3) -> FloatArray:
    """Orthonormal rigid-body motions of the point set, shape ``(3N, r)`` with r = 6 (5 if collinear).

    Columns span the three translations and the three rotations about the centroid.
    """
    n = x.shape[0]
    c = x - x.mean(axis=0)
    modes = np.zeros((n, 3, 6))
    for axis in range(3):
        modes[:, axis, axis] = 1.0
        omega = np.zeros(3)
        omega[axis] = 1.0
        modes[:, :, 3 + axis] = np.cross(omega, c)
    flat = modes.reshape(3 * n, 6)
    u, s, _ = np.linalg.svd(flat, full_matrices=False)
    keep = s > 1e-10 * max(s[0], 1e-300)
    return np.asarray(u[:, keep])
