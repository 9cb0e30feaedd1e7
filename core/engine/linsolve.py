"""Linear solves with the tangent: sparse LDL^T that reuses its symbolic factorization, a
pivoting LU fallback (optionally bordered by constraint modes), and the zero-energy modes that
the supports leave free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import qdldl
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from core.engine.tangent import Assembler
from core.types import FloatArray

__all__ = ["Factor", "SymmetricSolver", "solve_bordered", "zero_energy_modes"]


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
        return solve_bordered(asm.full(upper.data), rhs, None)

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

