"""Struts that bend: the discrete elastic rod's bending energy at a strut's interior nodes, vectorized.

A strut made of the members a-b and b-c (a node at b: a crossing, a load point) stores
``E = k (1 - cos theta)`` with ``theta`` the angle between ``u = x_b - x_a`` and ``v = x_c - x_b``
and ``k = 2 EI / (L0_ab + L0_bc)``. For small angles this is ``EI theta^2 / (2 l)`` with ``l`` the
mean segment length: a beam's ``EI kappa^2 / 2`` over the node's share of the strut, with the
discrete curvature ``kappa = theta / l`` (Bergou et al. 2008, "Discrete elastic rods"). A simply
supported strut in n segments deflects ``P L^3 / (48 EI) (1 + 2 / n^2)`` under a mid-span load and
buckles at Euler's ``pi^2 EI / L^2`` as n grows (tests/unit/engine/test_bending.py). The bending
moment at b is ``dE/dtheta = k sin(theta)``.

The compiled twins of these terms live beside the kernels that inline them
(``core.engine.relax`` for the forces, ``core.engine.tangent`` for the energy and the tangent).
"""

from __future__ import annotations

import numpy as np

from core.types import FloatArray, FloatNx3, IntArray

__all__ = ["hinge_angles", "hinge_forces", "hinge_moments"]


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
