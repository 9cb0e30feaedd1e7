"""Stability verdict: the smallest eigenvalue of the reduced tangent stiffness.

The tangent stiffness is reduced to the degrees of freedom that move (supports
and ground contacts held). Rigid-body motions that no support removes are
deflated (shifted to a large eigenvalue) so a free-standing tensegrity is
judged on its deformations only. A form is ``stable`` when the smallest
eigenvalue is positive beyond round-off (Connelly & Whiteley 1996; Schenk,
Guest & Herder 2007 for prestress stability).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.engine.jit import njit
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


def stability(net: Network, x: FloatNx3, rigid_free: bool = False, factor: Factor | None = None,
              r: FloatNx3 | None = None) -> Stability:
    """Smallest eigenvalue of the tangent stiffness over the moving degrees of freedom.

    ``rigid_free``: the supports leave rigid-body motions free; those the tangent does not
    resist are deflated. ``factor``: the structure and LDL^T solver of a Newton polish that
    ended at ``x``, reused when the active dofs are the same (a numeric refactorization instead
    of a fresh ordering and symbolic analysis). ``r``: the residual at ``x``, when the caller has it.
    """
    if r is None:
        r = residual(net, x)[0]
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
        ldl = solver.factor_positive(asm.matrix(data), asm.key, asm.idle)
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


@functools.lru_cache(maxsize=16)
def _start(n: int) -> FloatArray:
    """A fixed Lanczos start vector: the same input gives the same digits (read-only, one per size)."""
    v = np.random.default_rng(0).standard_normal(n)
    v.flags.writeable = False
    return v


NEAREST_ZERO_STEPS = 300
"""Lanczos restarts at most for the eigenvalue nearest zero of a positive factorization; past them (a
tangent singular to round-off, whose pivots are noise: a refined weightless membrane's floating slack
knit) the verdict goes to spectrum slicing, whose shifts sit safely below zero."""
EIG_TOL = 1e-6
"""Relative accuracy of the Ritz vector in shift-invert Lanczos for the smallest eigenvalue; the eigenvalue
itself is a Rayleigh quotient, accurate to about its square (CHANGELOG 0.11.0)."""


LANCZOS_STEPS = 40
"""Steps of the unrestarted Lanczos run for the eigenvalue nearest zero before ARPACK's restarted one takes over:
a prestressed net's lowest mode stands apart from the next in its inverse, so a few steps separate it."""


def _nearest_zero(ldl: Any, asm: Assembler, data: FloatArray, n: int) -> float | None:
    """Eigenvalue nearest zero of the positive definite matrix ``ldl`` factors: shift-invert Lanczos, compiled
    and unrestarted on qdldl's factors (:func:`_ldl_lanczos`), else (or if that did not separate it in
    LANCZOS_STEPS) ARPACK's implicitly restarted one with 8 vectors."""
    if n <= 16:  # Lanczos needs more room than this
        return float(sla.eigvalsh(asm.full(data).toarray(), subset_by_index=[0, 0])[0])
    steps = min(n, LANCZOS_STEPS)
    if steps:
        if hasattr(ldl, "factors"):
            lower, d, perm = ldl.factors()
            top = _ldl_lanczos(lower.indptr.astype(np.int64), lower.indices.astype(np.int64), lower.data, d,
                               perm.astype(np.int64), _start(n), steps, EIG_TOL)
        else:  # PARDISO: its solves, the same iteration in Python
            top = _solve_lanczos(ldl.solve, _start(n), steps, EIG_TOL)
        if np.isfinite(top) and top > 0.0:
            return 1.0 / top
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


@njit(nogil=True)
def _ldl_solve(lp, li, lx, d, perm, b):  # pragma: no cover - compiled
    """x with A x = b from qdldl's factors: A[P][:, P] = (I + L) D (I + L)^T, L strictly lower in CSC."""
    n = d.shape[0]
    z = np.empty(n)
    for k in range(n):
        z[k] = b[perm[k]]
    for c in range(n):  # (I + L) z = y, column by column
        zc = z[c]
        for t in range(lp[c], lp[c + 1]):
            z[li[t]] -= lx[t] * zc
    for k in range(n):
        z[k] /= d[k]
    for c in range(n - 1, -1, -1):  # (I + L)^T w = z
        acc = z[c]
        for t in range(lp[c], lp[c + 1]):
            acc -= lx[t] * z[li[t]]
        z[c] = acc
    x = np.empty(n)
    for k in range(n):
        x[perm[k]] = z[k]
    return x


@njit(nogil=True)
def _ldl_lanczos(lp, li, lx, d, perm, v0, steps, tol):  # pragma: no cover - compiled
    """The largest eigenvalue theta of A^-1 (A positive definite, given by its LDL^T factors): Lanczos with full
    reorthogonalization (twice: Kahan's "twice is enough") from ``v0``, stopped when the Ritz pair's residual
    ``|beta_j s_j|`` is below ``tol`` times theta, ARPACK's test (Parlett, *The Symmetric Eigenvalue Problem*,
    sec. 13.2; Ericsson and Ruhe 1980 for the spectral transformation); 1 / theta, A's smallest eigenvalue, is
    then good to about the square of that. NaN when ``steps`` do not separate it."""
    n = d.shape[0]
    basis = np.zeros((steps + 1, n))
    basis[0] = v0 / np.sqrt(np.sum(v0 * v0))
    alpha = np.zeros(steps)
    off = np.zeros(steps)
    for j in range(steps):
        w = _ldl_solve(lp, li, lx, d, perm, basis[j])
        alpha[j] = np.sum(w * basis[j])
        for _ in range(2):
            c = basis[:j + 1] @ w
            w -= c @ basis[:j + 1]
        beta = np.sqrt(np.sum(w * w))
        top, last = _tridiagonal_top(alpha[:j + 1], off[:j])
        if j + 1 >= min(n, 3) and (abs(beta * last) <= tol * abs(top) or beta <= 1e-14 * abs(top)):
            return top
        if beta == 0.0:
            return np.nan
        basis[j + 1] = w / beta
        off[j] = beta
    return np.nan


def _solve_lanczos(solve: Any, v0: FloatArray, steps: int, tol: float) -> float:
    """:func:`_ldl_lanczos` with the solves of any factorization (``solve``), the loop in Python."""
    n = v0.shape[0]
    basis = np.zeros((steps + 1, n))
    basis[0] = v0 / np.linalg.norm(v0)
    alpha = np.zeros(steps)
    off = np.zeros(steps)
    for j in range(steps):
        w = np.array(solve(basis[j]), dtype=np.float64)
        alpha[j] = float(w @ basis[j])
        for _ in range(2):
            w -= (basis[:j + 1] @ w) @ basis[:j + 1]
        beta = float(np.linalg.norm(w))
        top, last = _tridiagonal_top(alpha[:j + 1], off[:j])
        if j + 1 >= min(n, 3) and (abs(beta * last) <= tol * abs(top) or beta <= 1e-14 * abs(top)):
            return float(top)
        if beta == 0.0:
            return float("nan")
        basis[j + 1] = w / beta
        off[j] = beta
    return float("nan")


@njit(nogil=True)
def _tridiagonal_top(diag, off):  # pragma: no cover - compiled
    """(the largest eigenvalue, the last component of its unit eigenvector) of the symmetric tridiagonal matrix
    with ``diag`` and ``off``: Sturm-sequence bisection to the last bit (Wilkinson, *The Algebraic Eigenvalue
    Problem*, sec. 5.38), then two steps of inverse iteration just above it, where T - theta I is negative
    definite and the elimination needs no pivoting."""
    m = diag.shape[0]
    lo = diag[0] - (abs(off[0]) if m > 1 else 0.0)
    hi = diag[0] + (abs(off[0]) if m > 1 else 0.0)
    for k in range(1, m):  # Gershgorin
        r = abs(off[k - 1]) + (abs(off[k]) if k < m - 1 else 0.0)
        lo = min(lo, diag[k] - r)
        hi = max(hi, diag[k] + r)
    tiny = 1e-300
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid <= lo or mid >= hi:
            break
        below = 0  # eigenvalues below mid: the negative pivots of T - mid I
        q = diag[0] - mid
        if q < 0.0:
            below += 1
        for k in range(1, m):
            q = diag[k] - mid - off[k - 1] * off[k - 1] / (q if q != 0.0 else tiny)
            if q < 0.0:
                below += 1
        if below == m:
            hi = mid
        else:
            lo = mid
    theta = hi
    shift = theta + 1e-12 * max(abs(theta), 1e-300)
    s = np.ones(m)
    piv = np.empty(m)
    for _ in range(2):  # inverse iteration: (T - shift I) y = s, Thomas elimination
        y = s.copy()
        piv[0] = diag[0] - shift
        for k in range(1, m):
            f = off[k - 1] / piv[k - 1]
            piv[k] = diag[k] - shift - f * off[k - 1]
            y[k] -= f * y[k - 1]
        y[m - 1] /= piv[m - 1]
        for k in range(m - 2, -1, -1):
            y[k] = (y[k] - off[k] * y[k + 1]) / piv[k]
        s = y / np.sqrt(np.sum(y * y))
    return theta, s[m - 1]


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
