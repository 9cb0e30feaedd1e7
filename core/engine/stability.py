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
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.engine.linsolve import LDLT, Factor, SymmetricSolver, ldlt, zero_energy_modes
from core.engine.mechanics import residual, unconstrained_modes
from core.engine.network import Network
from core.engine.tangent import Assembler, active_mask
from core.types import FloatArray, FloatNx3

__all__ = ["Stability", "stability", "load_work_on_modes"]

DENSE_LIMIT = 48
"""Largest reduced system (degrees of freedom) solved with a dense eigensolver: above it the verdict
comes from sparse factorizations (the inertia of LDL^T) and shift-invert Lanczos, never a dense matrix."""
SLICES = 60
"""Shifts at most that spectrum slicing tries to bracket the smallest eigenvalue (each four times the last)."""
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


def stability(net: Network, x: FloatNx3, rigid_free: bool = False, factor: Factor | None = None) -> Stability:
    """Smallest eigenvalue of the tangent stiffness over the moving degrees of freedom.

    ``rigid_free``: the supports leave rigid-body motions free; those the tangent does not
    resist are deflated. ``factor``: the structure and LDL^T solver of a Newton polish that
    ended at ``x``, reused when the active dofs are the same (a numeric refactorization instead
    of a fresh ordering and symbolic analysis).
    """
    r, _, _ = residual(net, x)
    act = active_mask(net, x, r).reshape(-1)
    n = int(act.sum())
    index = np.full(act.size, -1, dtype=np.int64)
    index[act] = np.arange(n)
    if n == 0:
        return Stability(np.inf, 0.0, True)
    if factor is not None and factor.assembler.key == index.tobytes():
        asm, solver = factor.assembler, factor.solver
    else:
        asm, solver = Assembler(net, index), SymmetricSolver()
    _, _, data = asm.upper(x)
    scale = float(np.max(np.abs(data[asm.diag_pos]), initial=0.0)) or 1.0
    free_modes = unconstrained_modes(net, x) if rigid_free else None
    if free_modes is None:
        # positive pivots: positive definite (Sylvester's law of inertia), and the smallest
        # eigenvalue is the one nearest zero, which shift-invert Lanczos finds in a few solves
        ldl = solver.factor_positive(asm.matrix(data), asm.key)
        if ldl is not None:
            lam = _nearest_zero(ldl, asm, data, n)
            if lam is not None:
                return Stability(lam, scale, lam > ROUNDOFF * scale)
    k = asm.full(data)
    modes = zero_energy_modes(k, None if free_modes is None else free_modes[act])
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


NEAREST_ZERO_STEPS = 300
"""Lanczos restarts at most for the eigenvalue nearest zero of a positive factorization; past them (a
tangent singular to round-off, whose pivots are noise: a refined weightless membrane's floating slack
knit) the verdict goes to spectrum slicing, whose shifts sit safely below zero."""
EIG_TOL = 1e-6
"""Relative accuracy of the Ritz vector in shift-invert Lanczos for the smallest eigenvalue; the eigenvalue
itself is a Rayleigh quotient, accurate to about its square (CHANGELOG 0.11.0)."""


def _nearest_zero(ldl: Any, asm: Assembler, data: FloatArray, n: int) -> float | None:
    """Eigenvalue nearest zero of the matrix ``ldl`` factors (shift-invert Lanczos, 8 vectors)."""
    if n <= 16:  # Lanczos needs more room than this
        return float(sla.eigvalsh(asm.full(data).toarray(), subset_by_index=[0, 0])[0])
    upper = asm.matrix(data)
    diag = data[asm.diag_pos]
    a = spla.LinearOperator((n, n), matvec=lambda v: upper @ v + upper.T @ v - diag * v, dtype=np.float64)
    op = spla.LinearOperator((n, n), matvec=ldl.solve, dtype=np.float64)
    try:
        vals = spla.eigsh(a, k=1, sigma=0.0, which="LM", OPinv=op, tol=EIG_TOL, ncv=8,
                          maxiter=NEAREST_ZERO_STEPS, v0=_start(n))[0]
    except spla.ArpackNoConvergence:
        return None
    return float(vals[0])


def _sparse_min_eigenvalue(k: sp.csc_matrix, modes: FloatArray | None, scale: float, n: int) -> float:
    return _sliced_min_eigenvalue(k, scale, n, modes)


def _inertia(k: sp.csc_matrix, sigma: float, previous: LDLT | None = None) -> tuple[int, LDLT] | None:
    """(negative eigenvalues of ``k - sigma I``, its LDL^T) by Sylvester's law of inertia: the negative
    pivots of an LDL^T factorization (:func:`core.engine.linsolve.ldlt`: fill-reducing order, no
    pivoting across its blocks), on ``previous``'s analysis when given (every shift has ``k``'s pattern);
    None when a pivot is zero."""
    upper = sp.triu(k - sigma * sp.identity(k.shape[0], format="csc"), format="csc")
    upper.sort_indices()
    try:
        ldl = ldlt(upper, previous)
    except Exception:  # noqa: BLE001 - a zero pivot: sigma is (numerically) an eigenvalue
        return None
    positive, negative, zero = ldl.inertia()
    if zero or positive + negative != k.shape[0]:
        return None
    return negative, ldl


def _sliced_min_eigenvalue(k: sp.csc_matrix, scale: float, n: int, modes: FloatArray | None = None) -> float:
    """The smallest eigenvalue of a large sparse symmetric ``k`` by spectrum slicing: LDL^T inertia
    counts at shifts growing fourfold downwards from just below zero bracket it (no eigenvalue below the last
    shift), and shift-invert Lanczos at that shift finds the eigenvalue nearest it, which is then the
    smallest (Ericsson and Ruhe 1980, the spectral transformation Lanczos method; Parlett, *The
    Symmetric Eigenvalue Problem*, the slicing by Sylvester's inertia). A shift that is itself an
    eigenvalue (a zero pivot) is nudged.

    ``modes`` (orthonormal, n x m): zero-energy rigid motions to leave out (a free piece). They lie at
    zero, above every shift, so the inertia counts do not see them; the shift-invert operator is
    projected off them (their images are zero: eigenvalues at infinity, never the nearest). A plain
    Lanczos run for the smallest eigenvalue with the modes deflated crawled instead: 320,000 ARPACK
    steps, 31 s, for a loose study piece of 1,600 unknowns whose contacts are 1e9 times stiffer than
    its softest mode."""
    first = -1e-9 * scale
    sigma = first
    found = None
    analysed: LDLT | None = None
    for _ in range(SLICES):
        found = _inertia(k, sigma, analysed)
        if found is None:
            sigma *= 1.001
            continue
        analysed = found[1]
        if found[0] == 0:
            break
        sigma *= 4.0
    if found is None or found[0] != 0:
        return -scale  # cannot happen for a finite matrix (its eigenvalues are bounded); a loud answer
    ldl = found[1]
    steps, tol = max(200, n), EIG_TOL
    m = 0 if modes is None else modes.shape[1]
    if sigma > 4.0 * first:  # no eigenvalue below the first shift (or its nudges): the smallest is near zero
        above = _inertia(k, ROUNDOFF * scale)
        if above is not None and above[0] > m:
            # the smallest eigenvalue lies within round-off of zero (the singular verdict is known);
            # a cluster there (a refined membrane's floating slack knit: hundreds of them) keeps Lanczos
            # from separating one to 1e-8 in any reasonable time, so a rough value will do
            steps, tol = 100, 1e-3
    v0 = _start(n)
    if modes is not None and modes.shape[1]:
        q = modes

        def solve(v: FloatArray) -> FloatArray:
            w = ldl.solve(v - q @ (q.T @ v))
            return w - q @ (q.T @ w)

        op = spla.LinearOperator((n, n), matvec=solve, dtype=np.float64)
        v0 = v0 - q @ (q.T @ v0)
    else:
        op = spla.LinearOperator((n, n), matvec=ldl.solve, dtype=np.float64)
    try:
        mu = spla.eigsh(k, k=1, sigma=sigma, which="LM", OPinv=op, tol=tol, ncv=min(n, 20),
                        maxiter=steps, v0=v0)[0]
        return float(np.min(mu))
    except spla.ArpackNoConvergence as exc:
        vals = exc.eigenvalues
        return float(np.min(vals)) if len(vals) else (0.0 if tol > EIG_TOL else sigma)
