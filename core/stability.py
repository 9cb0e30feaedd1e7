"""Stability verdict: the smallest eigenvalue of the reduced tangent stiffness.

The tangent stiffness is reduced to the degrees of freedom that move (supports
and ground contacts held). Rigid-body motions that no support removes are
deflated (shifted to a large eigenvalue) so a free-standing tensegrity is
judged on its deformations only. A form is ``stable`` when the smallest
eigenvalue is positive beyond round-off (Connelly & Whiteley 1996; Schenk,
Guest & Herder 2007 for prestress stability).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qdldl
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.mechanics import residual, unconstrained_modes
from core.network import Network
from core.newton import active_mask, assemble, zero_energy_modes
from core.types import FloatArray, FloatNx3

__all__ = ["Stability", "stability", "load_work_on_modes"]

DENSE_LIMIT = 2500
"""Largest reduced system (degrees of freedom) solved with a dense eigensolver."""
ROUNDOFF = 1e-10
"""Eigenvalues within this fraction of the largest stiffness count as zero."""


@dataclass(frozen=True)
class Stability:
    min_eigenvalue: float
    """Smallest eigenvalue of the reduced tangent stiffness, N/m."""
    scale: float
    """Largest diagonal entry of the reduced tangent stiffness, N/m."""
    stable: bool

    @property
    def singular(self) -> bool:
        return abs(self.min_eigenvalue) <= ROUNDOFF * self.scale


def load_work_on_modes(net: Network, modes: FloatArray) -> float:
    """Largest work rate of the loads on a unit free rigid motion, relative to the load size."""
    if modes.shape[1] == 0:
        return 0.0
    f = net.loads.reshape(-1)
    norm = float(np.linalg.norm(f))
    if norm == 0.0:
        return 0.0
    return float(np.max(np.abs(modes.T @ f))) / norm


def stability(net: Network, x: FloatNx3, rigid_free: bool = False) -> Stability:
    """Smallest eigenvalue of the tangent stiffness over the moving degrees of freedom.

    ``rigid_free``: the supports leave rigid-body motions free; those the tangent does not
    resist are deflated.
    """
    free_modes = unconstrained_modes(net, x) if rigid_free else None
    r, _, _ = residual(net, x)
    act = active_mask(net, x, r).reshape(-1)
    index = np.full(act.size, -1, dtype=np.int64)
    index[act] = np.arange(int(act.sum()))
    _, _, k = assemble(net, x, index)
    n = k.shape[0]
    if n == 0:
        return Stability(np.inf, 0.0, True)
    scale = float(np.max(np.abs(k.diagonal()), initial=0.0)) or 1.0
    modes = zero_energy_modes(k, None if free_modes is None else free_modes[act])
    if modes is None:
        lam = _ldl_min_eigenvalue(k)
        if lam is not None:
            return Stability(lam, scale, lam > ROUNDOFF * scale)
    if n <= DENSE_LIMIT:
        dense = k.toarray()
        if modes is not None:
            dense = dense + 2.0 * scale * (modes @ modes.T)
        lam = float(sla.eigvalsh(dense, subset_by_index=[0, 0])[0])
    else:
        lam = _sparse_min_eigenvalue(k, modes, scale, n)
    return Stability(lam, scale, lam > ROUNDOFF * scale)


def _start(n: int) -> FloatArray:
    """A fixed Lanczos start vector: the same input gives the same digits."""
    return np.random.default_rng(0).standard_normal(n)


def _ldl_min_eigenvalue(k: sp.csc_matrix) -> float | None:
    """Smallest eigenvalue when an LDL^T factorization shows k positive definite, else None.

    By Sylvester's law of inertia the signs of D count the signs of the eigenvalues; when all
    are positive the smallest eigenvalue is the one nearest zero, which shift-invert Lanczos
    finds in a few solves with the same factorization.
    """
    try:
        ldl = qdldl.Solver(k)
        d = ldl.factors()[1]
    except Exception:  # noqa: BLE001 - a zero pivot: no verdict from this route
        return None
    if not np.all(d > 0.0):
        return None
    n = k.shape[0]
    if n == 1:
        return float(k.toarray()[0, 0])
    op = spla.LinearOperator((n, n), matvec=ldl.solve, dtype=np.float64)
    try:
        vals = spla.eigsh(k, k=1, sigma=0.0, which="LM", OPinv=op, tol=1e-12, maxiter=10 * n,
                          v0=_start(n))[0]
    except spla.ArpackNoConvergence:
        return None
    return float(vals[0])


def _sparse_min_eigenvalue(k: sp.csc_matrix, modes: FloatArray | None, scale: float, n: int) -> float:
    if modes is not None:
        shift = 2.0 * scale

        def matvec(v: FloatArray) -> FloatArray:
            return k @ v + shift * (modes @ (modes.T @ v))

        op = spla.LinearOperator((n, n), matvec=matvec, dtype=np.float64)
        return float(spla.eigsh(op, k=1, which="SA", tol=1e-8, maxiter=20 * n, v0=_start(n))[0][0])
    # shift-invert at a small negative shift finds the eigenvalue nearest zero;
    # a positive-definite check (symmetric LU pivots) tells whether that is the smallest
    sigma = -1e-9 * scale
    try:
        near = float(np.min(spla.eigsh(k, k=1, sigma=sigma, which="LM", tol=1e-10, v0=_start(n))[0]))
    except (RuntimeError, spla.ArpackNoConvergence):
        near = np.nan
    if np.isfinite(near) and near > 0.0 and _positive_pivots(k):
        return near
    try:
        return float(spla.eigsh(k, k=1, which="SA", tol=1e-8, maxiter=20 * n, v0=_start(n))[0][0])
    except spla.ArpackNoConvergence as exc:
        vals = exc.eigenvalues
        return float(np.min(vals)) if len(vals) else (near if np.isfinite(near) else -0.0)


def _positive_pivots(k: sp.csc_matrix) -> bool:
    """True when an LDL^T-like factorization with diagonal pivots has all pivots positive."""
    try:
        lu = spla.splu(
            k, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )
    except RuntimeError:
        return False
    if not (np.all(lu.perm_r == lu.perm_c)):
        return False
    return bool(np.all(lu.U.diagonal() > 0.0))
