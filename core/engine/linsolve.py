"""Linear solves with the tangent: sparse LDL^T that reuses its symbolic factorization, a
pivoting LU fallback (optionally bordered by constraint modes), and the zero-energy modes that
the supports leave free.

Two LDL^T codes, by size: qdldl (a simplicial up-looking factorization: no threads, no BLAS, the
least overhead) below :data:`PARDISO_MIN_DOF` unknowns, Intel MKL's PARDISO (supernodal, BLAS-3 on
every core; Schenk and Gaertner 2004) from there up. Both give the inertia of what they factor.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import importlib.util
from dataclasses import dataclass
from typing import Any

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.engine.tangent import Assembler
from core.types import FloatArray

HAS_PARDISO = importlib.util.find_spec("pypardiso") is not None
"""MKL ships for x86_64 only (pyproject.toml): elsewhere every tangent goes to qdldl. The module is
imported at the first large factorization, not here: importing it takes 0.6 s, which every process
(a command, a worker, a small solve) would pay."""

__all__ = ["HAS_PARDISO", "LDLT", "PARDISO_MIN_DOF", "Factor", "SymmetricSolver", "ldlt", "solve_bordered",
           "zero_energy_modes"]

PARDISO_MIN_DOF = 2000
"""Unknowns from which a tangent is factored by PARDISO instead of qdldl: whole warm solves cross over
near 1,450 unknowns on the developers' 2-core machine (the measurements: CHANGELOG 0.10.0 and 0.11.0)."""
PARDISO_PERTURBATION = 13
"""PARDISO replaces a pivot below 10^-this times the matrix's norm (iparm 10) and counts it; a count
above zero is read as a zero pivot, as qdldl's would be (qdldl stops there)."""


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


@functools.cache
def _pardiso_library() -> Any:
    """One PyPardisoSolver, for its handle on MKL: finding the library takes 0.4 s (ctypes.util.find_library).

    From here on OpenBLAS (numpy's and scipy's BLAS) runs on one thread. PARDISO's threads take both
    cores, and between its solves ARPACK orthogonalises with OpenBLAS, whose idle threads would spin
    against them."""
    import pypardiso
    from threadpoolctl import ThreadpoolController

    ThreadpoolController().select(internal_api="openblas").limit(limits=1)
    return pypardiso.PyPardisoSolver(mtype=-2)


def _pardiso_handle() -> Any:
    """A PARDISO instance of its own (its internal pointers, parameters and permutation) on the loaded library."""
    handle = copy.copy(_pardiso_library())
    handle.pt = np.zeros_like(handle.pt)
    handle.iparm = np.zeros_like(handle.iparm)
    handle.perm = np.zeros(0, dtype=np.int32)
    return handle


class _Pardiso:
    """PARDISO on one sparsity pattern (real symmetric indefinite, matrix type -2): the analysis
    (AMD ordering, symbolic factorization) once, then numeric factorizations and solves."""

    def __init__(self, upper: sp.csc_matrix) -> None:
        n, nnz = upper.shape[0], upper.nnz
        self.pattern = (upper.indptr.copy(), upper.indices.copy())
        # PARDISO reads the upper triangle row by row: the CSC pattern transposed, as a gather of the data
        order = sp.csc_matrix((np.arange(nnz, dtype=np.float64), upper.indices, upper.indptr), shape=(n, n)).tocsr()
        order.sort_indices()
        self._gather = order.data.astype(np.int64)
        # one-based row pointers and column indices, made once (pypardiso's own call makes them at every call)
        self._ia = (order.indptr + 1).astype(np.int32)
        self._ja = (order.indices + 1).astype(np.int32)
        self._data = np.zeros(nnz)
        self._n = n
        self._solver = _pardiso_handle()
        for index, value in ((1, 1), (2, 0), (10, PARDISO_PERTURBATION)):  # own settings, AMD, perturbation
            self._solver.set_iparm(index, value)
        self._call(11, np.zeros(n))

    def _call(self, phase: int, rhs: FloatArray) -> FloatArray:
        """One call of MKL's ``pardiso`` (phase 11 analysis, 22 numeric factorization, 33 solve, -1 release)."""
        solver = self._solver
        out = np.zeros_like(rhs)
        error = ctypes.c_int32(0)
        i32 = ctypes.POINTER(ctypes.c_int32)
        f64 = ctypes.POINTER(ctypes.c_double)
        solver._mkl_pardiso(solver.pt.ctypes.data_as(ctypes.POINTER(solver._pt_type[0])),
                            ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(1)),  # maxfct, mnum
                            ctypes.byref(ctypes.c_int32(-2)), ctypes.byref(ctypes.c_int32(phase)),
                            ctypes.byref(ctypes.c_int32(self._n)), self._data.ctypes.data_as(f64),
                            self._ia.ctypes.data_as(i32), self._ja.ctypes.data_as(i32),
                            solver.perm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(1)),  # one right-hand side
                            solver.iparm.ctypes.data_as(i32), ctypes.byref(ctypes.c_int32(0)),  # no messages
                            rhs.ctypes.data_as(f64), out.ctypes.data_as(f64), ctypes.byref(error))
        if error.value != 0:
            raise ArithmeticError(f"PARDISO error {error.value} in phase {phase}")
        return out

    def factor(self, upper: sp.csc_matrix) -> None:
        np.take(upper.data, self._gather, out=self._data)
        self._call(22, np.zeros(self._n))

    def solve(self, rhs: FloatArray) -> FloatArray:
        return self._call(33, np.ascontiguousarray(rhs, dtype=np.float64))

    def inertia(self) -> tuple[int, int, int]:
        iparm = self._solver.iparm
        return int(iparm[21]), int(iparm[22]), int(iparm[13])

    def __del__(self) -> None:  # MKL holds the factors outside Python's heap
        try:
            self._call(-1, np.zeros(self._n))
        except Exception:  # noqa: BLE001, S110 - at interpreter exit the library may be gone
            pass


class _Qdldl:
    """qdldl's LDL^T behind the same face as :class:`_Pardiso` (a zero pivot raises when it analyses)."""

    def __init__(self, upper: sp.csc_matrix) -> None:
        self.pattern = (upper.indptr.copy(), upper.indices.copy())
        self._ldl = qdldl.Solver(upper, upper=True)
        self._factors: tuple[sp.csc_matrix, FloatArray, np.ndarray] | None = None

    def factors(self) -> tuple[sp.csc_matrix, FloatArray, np.ndarray]:
        """(L strictly lower, CSC; D; the permutation P) with ``A[P][:, P] = (I + L) D (I + L)^T``, copied out of
        qdldl once per numeric factorization."""
        if self._factors is None:
            lower, d, perm = self._ldl.factors()
            self._factors = (lower, np.asarray(d, dtype=np.float64), np.asarray(perm))
        return self._factors

    def factor(self, upper: sp.csc_matrix) -> None:
        self._factors = None
        try:
            self._ldl.update(upper, upper=True)
        except Exception:
            # qdldl leaves nothing usable behind a zero pivot: no pattern matches this one any more,
            # so the next ldlt() on it analyses afresh
            self.pattern = (np.zeros(0, np.int32), np.zeros(0, np.int32))
            raise

    def solve(self, rhs: FloatArray) -> FloatArray:
        return np.asarray(self._ldl.solve(rhs))

    def inertia(self) -> tuple[int, int, int]:
        d = self.factors()[1]
        if not np.all(np.isfinite(d)):
            return 0, 0, d.size
        return int(np.count_nonzero(d > 0.0)), int(np.count_nonzero(d < 0.0)), int(np.count_nonzero(d == 0.0))


LDLT = _Pardiso | _Qdldl
"""A factorization: ``solve(rhs)``, and ``inertia()`` as (positive, negative, zero) pivot counts."""


def ldlt(upper: sp.csc_matrix, previous: LDLT | None = None) -> LDLT:
    """LDL^T of the upper-triangle CSC ``upper``: a numeric factorization on ``previous``'s analysis
    when given (the same pattern), else a new one by size (:data:`PARDISO_MIN_DOF`). A zero pivot raises,
    except in a qdldl refactorization, which shows it in ``inertia()`` and in non-finite solutions
    (checking its pivots on every Newton step would cost a copy of the factor)."""
    if previous is not None and not (np.array_equal(previous.pattern[0], upper.indptr)
                                     and np.array_equal(previous.pattern[1], upper.indices)):
        previous = None
    if previous is not None:
        previous.factor(upper)
        out = previous
    elif HAS_PARDISO and upper.shape[0] >= PARDISO_MIN_DOF:
        out = _Pardiso(upper)
        out.factor(upper)
    else:
        return _Qdldl(upper)  # qdldl factors as it analyses
    if isinstance(out, _Pardiso) and out.inertia()[2]:
        raise ZeroDivisionError("a zero pivot")
    return out


IDLE_FACTORS = 2
"""qdldl factorizations kept idle per sparsity structure (on its :class:`~core.engine.tangent.Assembler`'s
``idle`` list) for the next solver of that structure: a refactorization instead of a new ordering and symbolic
analysis, which is most of a small net's factorization (0.42 against 0.06 ms on the 192 unknowns of
cable-net-10). PARDISO's are not kept: they hold the factors of a large tangent outside Python's heap."""


class SymmetricSolver:
    """Sparse LDL^T (:func:`ldlt`) that reuses its symbolic factorization while the pattern holds, taking an idle
    one of the same structure when it starts (and leaving its own there when it is dropped); SuperLU when LDL^T
    without pivoting breaks down."""

    def __init__(self) -> None:
        self._key: bytes | None = None
        self._ldl: LDLT | None = None
        self._idle: list[LDLT] | None = None
        self._fresh = False
        """The last :meth:`solve` was by the LDL^T factorization ``_ldl`` holds (not by the LU fallback)."""

    def _factor(self, upper: sp.csc_matrix, key: bytes, idle: list[LDLT] | None = None) -> LDLT:
        """LDL^T of ``upper``: a numeric refactorization when ``key`` (the pattern) is the last one's, or on an
        analysis from ``idle`` (the structure's idle factorizations). Raises on a zero pivot (what is kept for
        the next matrix, :func:`ldlt` decides)."""
        previous = self._ldl if key == self._key else None
        if previous is None and idle:
            try:
                previous = idle.pop()
            except IndexError:  # another thread took the last one
                previous = None
        ldl = ldlt(upper, previous)
        self._ldl, self._key, self._idle = ldl, key, idle
        return ldl

    def __del__(self) -> None:
        idle, ldl = self._idle, self._ldl
        if idle is not None and isinstance(ldl, _Qdldl) and len(idle) < IDLE_FACTORS:
            idle.append(ldl)

    def solve(self, upper: sp.csc_matrix, rhs: FloatArray, key: bytes, asm: Assembler) -> FloatArray | None:
        """Solve with the upper-triangle matrix ``upper`` (pattern identified by ``key``)."""
        self._fresh = False
        try:
            sol = self._factor(upper, key, asm.idle).solve(rhs)
            if np.all(np.isfinite(sol)):
                self._fresh = True
                return np.asarray(sol)
        except Exception:  # noqa: BLE001 - zero pivot: fall back to pivoting LU
            pass
        return solve_bordered(asm.full(upper.data), rhs, None)

    @property
    def factored(self) -> bool:
        """The last :meth:`solve` was by LDL^T (its factorization serves :meth:`resolve`), not by the LU fallback."""
        return self._fresh

    def resolve(self, rhs: FloatArray) -> FloatArray | None:
        """A solve with the factorization of the last :meth:`solve`'s matrix; None when that was not solved by
        LDL^T or the result is not finite."""
        if self._ldl is None or not self._fresh:
            return None
        try:
            sol = np.asarray(self._ldl.solve(rhs))
        except Exception:  # noqa: BLE001 - a broken factorization: no chord step
            return None
        return sol if np.all(np.isfinite(sol)) else None

    def factor_positive(self, upper: sp.csc_matrix, key: bytes, idle: list[LDLT] | None = None) -> LDLT | None:
        """The LDL^T of ``upper`` when every pivot is positive (positive definite), else None."""
        self._fresh = False
        try:
            ldl = self._factor(upper, key, idle)
        except Exception:  # noqa: BLE001 - a zero pivot: not positive definite by this route
            return None
        return ldl if ldl.inertia()[0] == upper.shape[0] else None


@dataclass(frozen=True)
class Factor:
    """An assembler and the LDL^T solver that factored its matrix last."""

    assembler: Assembler
    solver: SymmetricSolver


def solve_bordered(k: sp.csc_matrix, rhs: FloatArray, border: FloatArray | None) -> FloatArray | None:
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

