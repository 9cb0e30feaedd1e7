"""Nodal residuals and rigid-body modes, vectorized: the elements' reference twins summed.

Used by the solver front, the Newton polish and the stability check (the
tangent stiffness itself is assembled by the compiled kernels, core.engine.tangent).
The tests' independent checks are *not* built on this module.
Sign convention: member force ``T`` is positive in tension; the residual is the
out-of-balance force on each node, ``R = loads + sum of member pulls``.
"""

from __future__ import annotations

import numpy as np

from core.engine.elements import FORCES
from core.engine.elements.members import member_state
from core.engine.network import Network
from core.types import FloatArray, FloatM, FloatNx3

__all__ = ["member_state", "residual", "rigid_body_modes", "unconstrained_modes"]


def residual(net: Network, x: FloatNx3) -> tuple[FloatNx3, FloatM, FloatM]:
    """Out-of-balance nodal forces (N) at positions ``x`` (members, bent struts, contacts), with member
    lengths and forces."""
    d, length, force = member_state(net, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        pull = d * (force / np.where(length > 0.0, length, np.inf))[:, None]
    n = net.n_nodes
    r = net.loads.copy()
    for axis in range(3):
        r[:, axis] += np.bincount(net.edges[:, 0], weights=pull[:, axis], minlength=n)
        r[:, axis] -= np.bincount(net.edges[:, 1], weights=pull[:, axis], minlength=n)
    for element in FORCES:
        data = element.bundle(net)
        if len(data.nodes):
            r += element.forces(x, data)[0]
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


def unconstrained_modes(net: Network, x: FloatNx3 | None = None) -> FloatArray:
    """Rigid-body motions (3N, k) of the nodes at ``x`` that the supports leave free, orthonormal.

    With the ground on, only the horizontal motions (x, y translation and
    rotation about z) count: the ground itself resists the others.
    """
    x = net.nodes if x is None else x
    pinned = np.flatnonzero(net.fixed.all(axis=1))
    if len(pinned) >= 3:
        p = x[pinned] - x[pinned[0]]
        if np.linalg.matrix_rank(p, tol=1e-9 * max(float(np.abs(p).max()), 1e-300)) >= 2:
            return np.zeros((3 * net.n_nodes, 0))  # three non-collinear pins hold every rigid motion
    modes = rigid_body_modes(x)
    if net.ground:
        c = x - x.mean(axis=0)
        n = net.n_nodes
        horiz = np.zeros((n, 3, 3))
        horiz[:, 0, 0] = 1.0
        horiz[:, 1, 1] = 1.0
        horiz[:, 0, 2] = -c[:, 1]
        horiz[:, 1, 2] = c[:, 0]
        u, s, _ = np.linalg.svd(horiz.reshape(3 * n, 3), full_matrices=False)
        modes = u[:, s > 1e-10 * max(s[0], 1e-300)]
    fixed = net.fixed.reshape(-1)
    if not fixed.any():
        return modes
    held = modes[fixed]
    _, s, vt = np.linalg.svd(held, full_matrices=True)
    rank = int(np.sum(s > 1e-9 * max(float(s[0]) if s.size else 0.0, 1e-300)))
    null = vt[rank:].T
    free_modes = modes @ null
    free_modes[fixed] = 0.0
    if free_modes.shape[1]:
        q, r = np.linalg.qr(free_modes)
        keep = np.abs(np.diag(r)) > 1e-9
        free_modes = q[:, keep]
    return free_modes
