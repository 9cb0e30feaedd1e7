"""Newton polish: damped tangent-stiffness steps on the total potential energy.

Starts from a point dynamic relaxation brought near equilibrium. Each step
solves ``(K + mu diag|K|) dx = R``: with ``mu = 0`` it is Newton's method
(quadratic convergence near a stable equilibrium); where the tangent is
indefinite or the step would not lower the energy, ``mu`` grows and the step
turns toward a scaled relaxation step (Levenberg-Marquardt damping). Steps are
accepted when they lower the potential energy or the residual.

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
    "NewtonOutcome", "newton_polish", "active_mask", "residual_norms", "assemble", "zero_energy_modes",
]

GROUND_GAP = 1e-12
"""Height (in units of the network size) below which a node counts as touching the ground."""
MU_MAX = 1e8
"""Largest damping factor before a polish is given up (dimensionless)."""
STEP_CAP = 0.5
"""Largest nodal move of one step, in units of the median rest length."""


@dataclass(frozen=True)
class NewtonOutcome:
    x: FloatNx3
    converged: bool
    iterations: int
    residual_abs: float
    residual_rel: float
    reason: str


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
def _assemble_kernel(x, ei, ej, rest, ea, cable, loads, dof):  # pragma: no cover - compiled
    n = x.shape[0]
    m = ei.shape[0]
    r = loads.copy()
    energy = 0.0
    for a in range(n):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    ndof = 0
    for q in range(dof.shape[0]):
        if dof[q] >= 0:
            ndof += 1
    rows = np.empty(36 * m + ndof, np.int64)
    cols = np.empty(36 * m + ndof, np.int64)
    vals = np.empty(36 * m + ndof)
    nnz = 0
    # explicit diagonal: the sparsity pattern depends on the active dofs only, so one symbolic
    # factorization serves every Newton step with the same contact set
    for q in range(dof.shape[0]):
        if dof[q] >= 0:
            rows[nnz] = dof[q]
            cols[nnz] = dof[q]
            vals[nnz] = 0.0
            nnz += 1
    blk = np.empty((3, 3))
    b = np.empty(3)
    for k in range(m):
        i = ei[k]
        j = ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        kax = ea[k] / rest[k]
        ext = length - rest[k]
        if cable[k] and ext < 0.0:
            kax = 0.0  # slack: zero force and stiffness, entries kept as explicit zeros
        t = kax * ext
        energy += 0.5 * kax * ext * ext
        if length <= 0.0:
            length = 1.0
            d0 = d1 = d2 = 0.0
        b[0] = d0 / length
        b[1] = d1 / length
        b[2] = d2 / length
        g = t / length
        for p in range(3):
            r[i, p] += t * b[p]
            r[j, p] -= t * b[p]
            for q in range(3):
                blk[p, q] = (kax - g) * b[p] * b[q]
            blk[p, p] += g
        for p in range(3):
            di = dof[3 * i + p]
            dj = dof[3 * j + p]
            for q in range(3):
                qi = dof[3 * i + q]
                qj = dof[3 * j + q]
                v = blk[p, q]
                if di >= 0 and qi >= 0:
                    rows[nnz] = di
                    cols[nnz] = qi
                    vals[nnz] = v
                    nnz += 1
                if dj >= 0 and qj >= 0:
                    rows[nnz] = dj
                    cols[nnz] = qj
                    vals[nnz] = v
                    nnz += 1
                if di >= 0 and qj >= 0:
                    rows[nnz] = di
                    cols[nnz] = qj
                    vals[nnz] = -v
                    nnz += 1
                if dj >= 0 and qi >= 0:
                    rows[nnz] = dj
                    cols[nnz] = qi
                    vals[nnz] = -v
                    nnz += 1
    return r, energy, rows[:nnz], cols[:nnz], vals[:nnz]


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
        n = int(dof.max(initial=-1)) + 1
        self.n = n
        _, _, rows, cols, _ = self._kernel(net.nodes)
        self._upper = rows <= cols
        keys = cols[self._upper] * max(n, 1) + rows[self._upper]
        uniq, self._pos = np.unique(keys, return_inverse=True)
        self._indices = (uniq % max(n, 1)).astype(np.int32)
        self._indptr = np.searchsorted(uniq // max(n, 1), np.arange(n + 1)).astype(np.int32)
        self._nnz = len(uniq)
        self.diag_pos = self._indptr[1:] - 1  # the diagonal closes each column of an upper CSC

    def _kernel(self, x: FloatNx3):  # type: ignore[no-untyped-def]
        net = self.net
        return _assemble_kernel(x, net.edges[:, 0], net.edges[:, 1], net.rest_length, net.ea, net.is_cable,
                                net.loads, self.dof)

    def upper(self, x: FloatNx3) -> tuple[FloatNx3, float, FloatArray]:
        """Residual, energy and the upper-triangle CSC data at ``x``."""
        r, energy, _, _, vals = self._kernel(x)
        data = np.bincount(self._pos, weights=vals[self._upper], minlength=self._nnz).astype(np.float64)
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

    def solve(self, upper: sp.csc_matrix, rhs: FloatArray, key: bytes, asm: Assembler) -> FloatArray | None:
        """Solve with the upper-triangle matrix ``upper`` (pattern identified by ``key``)."""
        try:
            if self._ldl is not None and key == self._key:
                self._ldl.update(upper, upper=True)
            else:
                self._ldl, self._key = qdldl.Solver(upper, upper=True), key
            sol = self._ldl.solve(rhs)
            if np.all(np.isfinite(sol)):
                return np.asarray(sol)
        except Exception:  # noqa: BLE001 - zero pivot: fall back to pivoting LU
            self._ldl = None
        return _solve(asm.full(upper.data), rhs, None)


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
    damped = 0
    for it in range(max_iter + 1):
        if rel <= tol_rel:
            return NewtonOutcome(x, True, it, res, rel, "converged")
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
                trial = x + full.reshape(-1, 3)
                if net.ground:
                    below = net.free[:, 2] & (trial[:, 2] < 0.0)
                    trial[below, 2] = 0.0
                t_res, t_rel, t_r, t_energy = _state(net, trial)
                if np.isfinite(t_energy) and (t_energy < energy or t_res < 0.5 * res or t_rel <= tol_rel):
                    accepted = True
                    x, res, rel, r, energy = trial, t_res, t_rel, t_r, t_energy
                    mu = 0.0 if mu < 1e-9 else mu * 0.1
                    break
            if max_damped_steps is not None and damped >= max_damped_steps:
                return NewtonOutcome(x, False, it, res, rel, "Newton steps needed damping: too far out")
            damped += 1
            mu = max(mu * 10.0, 1e-6)
            if mu > MU_MAX:
                return NewtonOutcome(x, False, it, res, rel, "no step lowers the energy or the residual")
    return NewtonOutcome(x, False, max_iter, res, rel, "Newton iteration budget used")
