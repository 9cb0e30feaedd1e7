"""Member forces, nodal residuals and the tangent stiffness, vectorized.

Used by the solver front, the Newton polish and the stability check (the
tangent stiffness itself is assembled by the compiled kernel in core.newton).
The tests' independent checks are *not* built on this module.
Sign convention: member force ``T`` is positive in tension; the residual is the
out-of-balance force on each node, ``R = loads + sum of member pulls``.
"""

from __future__ import annotations

import numpy as np

from core.network import Network
from core.types import FloatArray, FloatM, FloatNx3

__all__ = ["member_state", "residual", "rigid_body_modes"]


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
