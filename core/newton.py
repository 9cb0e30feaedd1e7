"""Newton polish: damped tangent-stiffness steps on the total potential energy.

Starts from a point dynamic relaxation brought near equilibrium. Each step
solves ``(K + mu diag|K|) dx = R``: with ``mu = 0`` it is Newton's method
(quadratic convergence near a stable equilibrium); where the tangent is
indefinite or the step would not lower the energy, ``mu`` grows and the step
turns toward a scaled relaxation step (Levenberg-Marquardt damping). Along each
direction a backtracking line search (quadratic interpolation of the energy)
looks for a point that lowers the potential energy enough (Armijo) or halves
the residual before damping is raised.

Active sets: slack cables drop out of the tangent (zero stiffness and force
while shorter than their rest length); free nodes on the ground plane with a
downward residual are held at z = 0 and released when pulled up. Rigid-body
modes that no support removes are closed with Lagrange multipliers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.mechanics import residual, unconstrained_modes
from core.network import Network
from core.types import BoolNx3, FloatArray, FloatNx3

__all__ = [
    "Factor", "NewtonOutcome", "newton_polish", "active_mask", "residual_norms", "assemble", "zero_energy_modes",
]

GROUND_GAP = 1e-12
"""Height (in units of the network size) below which a node counts as touching the ground."""
MU_MAX = 1e8
"""Largest damping factor before a polish is given up (dimensionless)."""
STEP_CAP = 0.5
"""Largest nodal move of one step, in units of the median rest length."""
LINE_SEARCH_STEPS = 6
"""Backtracking trials along one Newton direction before the step is damped instead."""


@dataclass(frozen=True)
class NewtonOutcome:
    x: FloatNx3
    converged: bool
    iterations: int
    residual_abs: float
    residual_rel: float
    reason: str
    energy_drop: float = 0.0
    """Potential energy the accepted steps released, J (>= 0)."""
    factor: Factor | None = None
    """The tangent's structure and LDL^T solver as last used, for a stability check to reuse."""


def active_mask(net: Network, x: FloatNx3, r: FloatNx3) -> BoolNx3:
    """Degrees of freedom that move: free, and not a node pressed onto the ground."""
    act = net.free.copy()
    if net.ground:
        gap = GROUND_GAP * net.size()
        pressed = (x[:, 2] <= gap) & (r[:, 2] <= 0.0)
        act[:, 2] &= ~pressed
    return act


def residual_norms(net: Network, x: FloatNx3) -> tuple[float, float, FloatNx3, FloatArray]:
    """(absolute N, relative, residual array, member forces) at ``x``."""
    r, _, force = residual(net, x)
    act = active_mask(net, x, r)
    res = float(np.max(np.abs(r[act]), initial=0.0))
    scale = max(
        float(np.max(np.abs(force), initial=0.0)),
        float(np.max(np.abs(net.loads), initial=0.0)),
        net.force_floor(),
    )
    rel = res / scale
    return res, rel, r, force


@nb.njit(cache=True, nogil=True)
def _pattern_kernel(ei, ej, dof):  # pragma: no cover - compiled
    """Upper-triangle CSC structure of the tangent over the active dofs, and for every member
    the data position of each of its 4 x 3 x 3 block entries (-1: lower triangle or held dof).

    Column ``c`` (node a, axis p) holds the active dofs <= c of node a and of its neighbours,
    sorted, so the diagonal closes each column."""
    n = dof.shape[0] // 3
    m = ei.shape[0]
    deg = np.zeros(n + 1, np.int64)
    for k in range(m):
        deg[ei[k] + 1] += 1
        deg[ej[k] + 1] += 1
    for a in range(n):
        deg[a + 1] += deg[a]
    adj = np.empty(2 * m, np.int64)
    fill = deg[:-1].copy()
    for k in range(m):
        adj[fill[ei[k]]] = ej[k]
        fill[ei[k]] += 1
        adj[fill[ej[k]]] = ei[k]
        fill[ej[k]] += 1
    ndof = 0
    for q in range(dof.shape[0]):
        if dof[q] >= 0:
            ndof += 1
    indptr = np.zeros(ndof + 1, np.int64)
    cap = 0
    for a in range(n):
        cap += 3 * 3 * (deg[a + 1] - deg[a] + 1)
    indices = np.empty(cap, np.int64)
    mark = np.full(ndof, -1, np.int64)
    nnz = 0
    for a in range(n):
        for p in range(3):
            c = dof[3 * a + p]
            if c < 0:
                continue
            start = nnz
            for t in range(deg[a], deg[a + 1] + 1):
                b = a if t == deg[a + 1] else adj[t]
                for q in range(3):
                    d = dof[3 * b + q]
                    if d >= 0 and d <= c and mark[d] != c:
                        mark[d] = c
                        indices[nnz] = d
                        nnz += 1
            indices[start:nnz] = np.sort(indices[start:nnz])
            indptr[c + 1] = nnz
    indices = indices[:nnz]
    pos = np.full((m, 4, 3, 3), -1, np.int64)
    for k in range(m):
        i = ei[k]
        j = ej[k]
        for p in range(3):
            for q in range(3):
                for e in range(4):
                    row = dof[3 * (i if e == 0 or e == 2 else j) + p]
                    col = dof[3 * (i if e == 0 or e == 3 else j) + q]
                    if row < 0 or col < 0 or row > col:
                        continue
                    lo = indptr[col]
                    hi = indptr[col + 1]
                    while lo < hi:  # binary search of row in the sorted column
                        mid = (lo + hi) // 2
                        if indices[mid] < row:
                            lo = mid + 1
                        else:
                            hi = mid
                    pos[k, e, p, q] = lo
    return indptr, indices, pos


@nb.njit(cache=True, nogil=True)
def _fill_kernel(x, ei, ej, rest, ea, cable, loads, pos, nnz):  # pragma: no cover - compiled
    """Residual, potential energy and the upper-triangle CSC data of the tangent at ``x``.

    Member block ``(EA/L0 - T/L) b b^T + (T/L) I`` enters as +blk at (i, i) and (j, j) and -blk
    at (i, j) and (j, i); a slack cable contributes nothing (its entries stay explicit zeros).
    """
    n = x.shape[0]
    r = loads.copy()
    data = np.zeros(nnz)
    energy = 0.0
    for a in range(n):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    b = np.empty(3)
    for k in range(ei.shape[0]):
        i = ei[k]
        j = ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        kax = ea[k] / rest[k]
        ext = length - rest[k]
        if cable[k] and ext < 0.0:
            continue  # slack: zero force and stiffness
        t = kax * ext
        energy += 0.5 * kax * ext * ext
        if length <= 0.0:
            continue
        b[0] = d0 / length
        b[1] = d1 / length
        b[2] = d2 / length
        g = t / length
        for p in range(3):
            r[i, p] += t * b[p]
            r[j, p] -= t * b[p]
            for q in range(3):
                v = (kax - g) * b[p] * b[q]
                if p == q:
                    v += g
                e0 = pos[k, 0, p, q]
                if e0 >= 0:
                    data[e0] += v
                e1 = pos[k, 1, p, q]
                if e1 >= 0:
                    data[e1] += v
                e2 = pos[k, 2, p, q]
                if e2 >= 0:
                    data[e2] -= v
                e3 = pos[k, 3, p, q]
                if e3 >= 0:
                    data[e3] -= v
    return r, energy, data


@nb.njit(cache=True, nogil=True)
def _state_kernel(x, ei, ej, rest, ea, cable, loads):  # pragma: no cover - compiled
    """Residual, potential energy and largest |member force| at ``x``."""
    r = loads.copy()
    energy = 0.0
    tmax = 0.0
    for a in range(x.shape[0]):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    for k in range(ei.shape[0]):
        i = ei[k]
        j = ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        ext = length - rest[k]
        if cable[k] and ext < 0.0:
            continue
        kax = ea[k] / rest[k]
        t = kax * ext
        energy += 0.5 * kax * ext * ext
        if abs(t) > tmax:
            tmax = abs(t)
        if length > 0.0:
            q = t / length
            r[i, 0] += q * d0
            r[i, 1] += q * d1
            r[i, 2] += q * d2
            r[j, 0] -= q * d0
            r[j, 1] -= q * d1
            r[j, 2] -= q * d2
    return r, energy, tmax


class Assembler:
    """Tangent stiffness over one set of active dofs: the sparsity structure is worked out once,
    each call only fills the numbers (upper triangle, CSC, for the LDL^T solver)."""

    def __init__(self, net: Network, dof: np.ndarray) -> None:
        self.net = net
        self.dof = dof
        self.key = dof.tobytes()
        self._ei = np.ascontiguousarray(net.edges[:, 0])
        self._ej = np.ascontiguousarray(net.edges[:, 1])
        indptr, indices, self._pos = _pattern_kernel(self._ei, self._ej, dof)
        self.n = len(indptr) - 1
        self._indptr = indptr.astype(np.int32)
        self._indices = indices.astype(np.int32)
        self._nnz = len(indices)
        self.diag_pos = self._indptr[1:] - 1  # the diagonal closes each column of an upper CSC

    def upper(self, x: FloatNx3) -> tuple[FloatNx3, float, FloatArray]:
        """Residual, energy and the upper-triangle CSC data at ``x``."""
        net = self.net
        r, energy, data = _fill_kernel(x, self._ei, self._ej, net.rest_length, net.ea, net.is_cable,
                                       net.loads, self._pos, self._nnz)
        return r, float(energy), data

    def matrix(self, data: FloatArray) -> sp.csc_matrix:
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))

    def full(self, data: FloatArray) -> sp.csc_matrix:
        u = self.matrix(data)
        return (u + u.T - sp.diags(data[self.diag_pos])).tocsc()


def assemble(net: Network, x: FloatNx3, dof: np.ndarray) -> tuple[FloatNx3, float, sp.csc_matrix]:
    """Residual (N), potential energy (J) and the full tangent stiffness over the dofs ``dof >= 0``."""
    asm = Assembler(net, dof)
    r, energy, data = asm.upper(x)
    return r, energy, asm.full(data)


def _state(net: Network, x: FloatNx3) -> tuple[float, float, FloatNx3, float]:
    """(absolute residual N, relative residual, residual array, energy J) at ``x``, compiled."""
    r, energy, tmax = _state_kernel(x, net.edges[:, 0], net.edges[:, 1], net.rest_length, net.ea, net.is_cable,
                                    net.loads)
    act = active_mask(net, x, r)
    res = float(np.max(np.abs(r[act]), initial=0.0))
    scale = max(float(tmax), float(np.max(np.abs(net.loads), initial=0.0)), net.force_floor())
    return res, res / scale, r, float(energy)


def zero_energy_modes(k: sp.spmatrix, modes: FloatArray | None, tol: float = 1e-9) -> FloatArray | None:
    """The part of the span of ``modes`` (columns, reduced dofs) that ``k`` does not resist.

    A rigid motion no support removes is a true zero-energy mode only when the
    prestress and loads do not stiffen it (a pendulum's swing is resisted by its
    tension, a floating prism's drift is not).
    """
    if modes is None or modes.shape[1] == 0:
        return None
    q, _ = np.linalg.qr(modes)
    small = q.T @ (k @ q)
    lam, vec = np.linalg.eigh(0.5 * (small + small.T))
    scale = float(np.max(np.abs(k.diagonal()), initial=0.0)) or 1.0
    keep = np.abs(lam) <= tol * scale
    return (q @ vec[:, keep]) if keep.any() else None


class SymmetricSolver:
    """Sparse LDL^T (qdldl) that reuses its symbolic factorization while the pattern holds;
    SuperLU when LDL^T without pivoting breaks down."""

    def __init__(self) -> None:
        self._key: bytes | None = None
        self._ldl: Any = None

    def _factor(self, upper: sp.csc_matrix, key: bytes) -> Any:
        """LDL^T of ``upper``: a numeric refactorization when ``key`` (the pattern) is the last one's.
        Raises (qdldl's error) on a zero pivot, leaving no factorization behind."""
        try:
            if self._ldl is not None and key == self._key:
                self._ldl.update(upper, upper=True)
            else:
                self._ldl, self._key = qdldl.Solver(upper, upper=True), key
        except Exception:
            self._ldl = None
            raise
        return self._ldl

    def solve(self, upper: sp.csc_matrix, rhs: FloatArray, key: bytes, asm: Assembler) -> FloatArray | None:
        """Solve with the upper-triangle matrix ``upper`` (pattern identified by ``key``)."""
        try:
            sol = self._factor(upper, key).solve(rhs)
            if np.all(np.isfinite(sol)):
                return np.asarray(sol)
        except Exception:  # noqa: BLE001 - zero pivot: fall back to pivoting LU
            pass
        return _solve(asm.full(upper.data), rhs, None)

    def factor_positive(self, upper: sp.csc_matrix, key: bytes) -> Any | None:
        """The LDL^T solver of ``upper`` when every pivot is positive (positive definite), else None."""
        try:
            ldl = self._factor(upper, key)
        except Exception:  # noqa: BLE001 - a zero pivot: not positive definite by this route
            return None
        return ldl if np.all(ldl.factors()[1] > 0.0) else None


@dataclass(frozen=True)
class Factor:
    """An assembler and the LDL^T solver that factored its matrix last."""

    assembler: Assembler
    solver: SymmetricSolver


def _solve(k: sp.csc_matrix, rhs: FloatArray, border: FloatArray | None) -> FloatArray | None:
    nb_ = 0 if border is None else border.shape[1]
    if nb_:
        c = sp.csc_matrix(border)
        k = sp.bmat([[k, c], [c.T, None]], format="csc")
        rhs = np.concatenate([rhs, np.zeros(nb_)])
    try:
        sol = spla.splu(
            k, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options={"SymmetricMode": True}
        ).solve(rhs)
    except RuntimeError:  # exactly singular
        return None
    if nb_:
        sol = sol[:-nb_]
    return sol if np.all(np.isfinite(sol)) else None


def newton_polish(
    net: Network,
    x: FloatNx3,
    *,
    tol_rel: float,
    max_iter: int = 15,
    rigid_free: bool = False,
    mu: float = 0.0,
    max_damped_steps: int | None = None,
) -> NewtonOutcome:
    """Damped Newton iterations from ``x`` until the relative residual is at most ``tol_rel``.

    ``rigid_free``: the supports leave rigid-body motions free; steps are kept orthogonal
    to those the tangent does not resist. ``mu``: initial damping (0 is plain Newton).
    ``max_damped_steps``: give up once this many steps needed damping (the start is outside
    Newton's region of fast convergence; relaxation is cheaper there).
    """
    x = x.copy()
    linear = SymmetricSolver()
    asm: Assembler | None = None
    cap = STEP_CAP * float(np.median(net.rest_length))
    res, rel, r, energy = _state(net, x)
    energy0 = energy
    damped = 0
    for it in range(max_iter + 1):
        if rel <= tol_rel:
            factor = Factor(asm, linear) if asm is not None else None
            return NewtonOutcome(x, True, it, res, rel, "converged", energy0 - energy, factor)
        if it == max_iter:
            break
        act = active_mask(net, x, r).reshape(-1)
        dof = np.full(act.size, -1, dtype=np.int64)
        dof[act] = np.arange(int(act.sum()))
        if asm is None or asm.key != dof.tobytes():
            asm = Assembler(net, dof)
        _, _, data = asm.upper(x)
        rhs = r.reshape(-1)[act]
        border = None
        if rigid_free:
            border = zero_energy_modes(asm.full(data), unconstrained_modes(net, x)[act])
        d0 = data[asm.diag_pos]
        diag = np.abs(d0)
        diag = np.where(diag > 0.0, diag, max(float(diag.max(initial=0.0)), 1.0))
        accepted = False
        while not accepted:
            damped_data = data
            if mu > 0.0:
                damped_data = data.copy()
                damped_data[asm.diag_pos] = d0 + mu * diag
            if border is not None:
                step = _solve(asm.full(damped_data), rhs, border)
            else:
                step = linear.solve(asm.matrix(damped_data), rhs, asm.key, asm)
            if step is not None and float(step @ rhs) > 0.0:
                longest = float(np.max(np.abs(step)))
                if longest > cap:
                    step *= cap / longest
                full = np.zeros(act.size)
                full[act] = step
                direction = full.reshape(-1, 3)
                slope = -float(step @ rhs)  # dE/d(alpha) at alpha = 0 (the residual is -grad E)
                alpha = 1.0
                for _ in range(LINE_SEARCH_STEPS):
                    trial = x + alpha * direction
                    if net.ground:
                        below = net.free[:, 2] & (trial[:, 2] < 0.0)
                        trial[below, 2] = 0.0
                    t_res, t_rel, t_r, t_energy = _state(net, trial)
                    if not np.isfinite(t_energy):
                        alpha *= 0.1
                        continue
                    if t_energy <= energy + 1e-4 * alpha * slope or t_res < 0.5 * res or t_rel <= tol_rel:
                        accepted = True
                        break
                    # minimum of the quadratic through E(0), E'(0) and E(alpha), kept in [0.1, 0.5] alpha
                    curv = t_energy - energy - slope * alpha
                    guess = -slope * alpha * alpha / (2.0 * curv) if curv > 0.0 else 0.5 * alpha
                    alpha = min(max(guess, 0.1 * alpha), 0.5 * alpha)
                if accepted:
                    x, res, rel, r, energy = trial, t_res, t_rel, t_r, t_energy
                    mu = 0.0 if mu < 1e-9 else mu * 0.1
                    break
            if max_damped_steps is not None and damped >= max_damped_steps:
                return NewtonOutcome(x, False, it, res, rel, "Newton steps needed damping: too far out",
                                     energy0 - energy)
            damped += 1
            mu = max(mu * 10.0, 1e-6)
            if mu > MU_MAX:
                return NewtonOutcome(x, False, it, res, rel, "no step lowers the energy or the residual",
                                     energy0 - energy)
    return NewtonOutcome(x, False, max_iter, res, rel, "Newton iteration budget used", energy0 - energy)
