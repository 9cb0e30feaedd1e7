"""What the elements share: the relaxation's mass factor, the central-difference Hessian of an exact
gradient, and the scatter of an element's block into the tangent's upper triangle."""

from __future__ import annotations

import numpy as np

from core.engine.jit import njit

__all__ = ["FD_STEP", "MASS_SAFETY", "block_positions", "fd_hessian", "scatter"]

MASS_SAFETY = 1.0
"""Factor on the relaxation's Gershgorin mass bound (dimensionless, >= 1 keeps the scheme stable): the
mass of a dof is ``0.5 MASS_SAFETY s`` with ``s`` its stiffness bound (the contacts weigh their
reactions by the same masses)."""
FD_STEP = 1e-7
"""Step of the central differences of an element's gradient, in units of its own size."""


@njit(nogil=True, inline="always", error_model="numpy")
def fd_hessian(gradient, x, data, q, rows, h, gp, gm, hess):  # pragma: no cover - compiled
    """The central difference (step ``h``) of ``gradient(x, data, q, out)`` over element ``q``'s nodes
    ``rows[q]``, symmetrized, into ``hess`` (3k, 3k). ``x`` is perturbed in place and restored."""
    k = rows.shape[1]
    for b in range(k):
        node = rows[q, b]
        for p in range(3):
            keep = x[node, p]
            x[node, p] = keep + h
            gradient(x, data, q, gp)
            x[node, p] = keep - h
            gradient(x, data, q, gm)
            x[node, p] = keep
            for a in range(k):
                for c in range(3):
                    hess[3 * a + c, 3 * b + p] = (gp[a, c] - gm[a, c]) / (2.0 * h)
    n = 3 * k
    for i in range(n):
        for j in range(i + 1, n):
            mean = 0.5 * (hess[i, j] + hess[j, i])
            hess[i, j] = mean
            hess[j, i] = mean


@njit(nogil=True, inline="always", error_model="numpy")
def scatter(data, pos, q, block):  # pragma: no cover - compiled
    """Element ``q``'s block (3k, 3k) into the tangent's data: ``pos[q, A, B, p, c]`` is the data position
    of node A's axis p against node B's axis c (-1: lower triangle or a held dof). Each position gets
    at most one entry of one element's block."""
    k = pos.shape[1]
    for a in range(k):
        for b in range(k):
            for p in range(3):
                for c in range(3):
                    e = pos[q, a, b, p, c]
                    if e >= 0:
                        data[e] += block[3 * a + p, 3 * b + c]


def block_positions(at: np.ndarray, pairs: tuple[tuple[int, int], ...], k: int) -> np.ndarray:
    """(E, k, k, 3, 3) data positions of each element's node blocks from the pattern's positions ``at``
    (len(pairs), E, 4, 3, 3) of its node pairs, entered as members (i, j): (i, i), (j, j), (i, j), (j, i)."""
    count = at.shape[1]
    pos = np.full((count, k, k, 3, 3), -1, np.int64)
    for t, (p, q) in enumerate(pairs):
        pos[:, p, p], pos[:, q, q] = at[t, :, 0], at[t, :, 1]
        pos[:, p, q], pos[:, q, p] = at[t, :, 2], at[t, :, 3]
    return pos
