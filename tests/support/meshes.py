"""Meshes and checks the engine's element tests share: the clamped disc of Hencky's problem, each node's
share of the area, and the tangent by central differences of the residual."""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from core.engine.mechanics import residual
from core.engine.network import Network


def hencky_disc(rings: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit disc in rings of 6k nodes, every other ring turned by half a step: (flat nodes, Delaunay
    triangles, the clamped rim)."""
    pts = [(0.0, 0.0)]
    for k in range(1, rings + 1):
        th = 2 * np.pi * np.arange(6 * k) / (6 * k) + (0.5 * np.pi / (6 * k) if k % 2 else 0.0)
        pts += [(k / rings * np.cos(t), k / rings * np.sin(t)) for t in th]
    xy = np.array(pts)
    return xy, Delaunay(xy).simplices, np.linalg.norm(xy, axis=1) > 1 - 1e-9


def area_shares(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Each node's share (m^2) of the flat area: a third of each of its triangles."""
    a, b, c = (xy[tri[:, i]] for i in range(3))
    area = 0.5 * np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    out = np.zeros(len(xy))
    for i in range(3):
        np.add.at(out, tri[:, i], area / 3)
    return out


def fd_tangent(net: Network, x: np.ndarray, h: float) -> np.ndarray:
    """The tangent stiffness (3N, 3N) by central differences of the vectorized residual, step ``h``."""
    n = x.size
    jac = np.zeros((n, n))
    for j in range(n):
        xp, xm = x.reshape(-1).copy(), x.reshape(-1).copy()
        xp[j] += h
        xm[j] -= h
        diff = residual(net, xp.reshape(-1, 3))[0] - residual(net, xm.reshape(-1, 3))[0]
        jac[:, j] = -diff.reshape(-1) / (2 * h)
    return jac
