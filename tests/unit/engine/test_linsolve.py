"""The two LDL^T codes (core.engine.linsolve): PARDISO from PARDISO_MIN_DOF unknowns, qdldl below. Each
is checked against closed forms that neither wrote: the eigenvalues of the grid Laplacian,
``4 - 2 cos(j pi / (m + 1)) - 2 cos(k pi / (m + 1))`` for j, k = 1..m (the Kronecker sum of two
second-difference matrices: Strang, *Computational Science and Engineering*, 2007, Sec. 3.5), so the
inertia of ``A - sigma I`` is a count of those below sigma, and ``A x = b`` by its residual."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from core.engine import linsolve
from core.engine.linsolve import ldlt

M = 76  # 5,776 unknowns: above PARDISO_MIN_DOF


def _laplacian(m: int) -> sp.csc_matrix:
    one = sp.diags([-np.ones(m - 1), 2 * np.ones(m), -np.ones(m - 1)], [-1, 0, 1])
    return sp.csc_matrix(sp.kron(one, sp.identity(m)) + sp.kron(sp.identity(m), one))


def _eigenvalues(m: int) -> np.ndarray:
    c = 2.0 * np.cos(np.arange(1, m + 1) * np.pi / (m + 1))
    return np.sort((4.0 - c[:, None] - c[None, :]).reshape(-1))


def _upper(a: sp.spmatrix) -> sp.csc_matrix:
    u = sp.triu(a, format="csc")
    u.sort_indices()
    return u


@pytest.fixture(params=["pardiso", "qdldl"])
def backend(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    if request.param == "qdldl":
        monkeypatch.setattr(linsolve, "PARDISO_MIN_DOF", 1 << 62)
    return str(request.param)


@pytest.mark.slow
def test_the_large_matrix_goes_to_pardiso_and_a_small_one_to_qdldl() -> None:
    assert M * M >= linsolve.PARDISO_MIN_DOF
    assert isinstance(ldlt(_upper(_laplacian(M))), linsolve._Pardiso)
    assert isinstance(ldlt(_upper(_laplacian(20))), linsolve._Qdldl)


@pytest.mark.parametrize("sigma", [0.0, 0.01, 0.5, 3.3])
def test_the_inertia_is_the_count_of_eigenvalues_below_the_shift(backend: str, sigma: float) -> None:
    lam = _eigenvalues(M)
    assert np.min(np.abs(lam - sigma)) > 1e-6  # no eigenvalue at the shift itself
    n = M * M
    ldl = ldlt(_upper(_laplacian(M) - sigma * sp.identity(n)))
    positive, negative, zero = ldl.inertia()
    assert (positive, negative, zero) == (int(np.sum(lam > sigma)), int(np.sum(lam < sigma)), 0)


def test_solves_to_round_off_and_refactors_on_its_analysis(backend: str) -> None:
    n = M * M
    a = _laplacian(M)
    b = np.random.default_rng(3).standard_normal(n)
    ldl = ldlt(_upper(a))
    x = ldl.solve(b)
    assert np.max(np.abs(a @ x - b)) < 1e-9 * np.max(np.abs(b))
    shifted = a - 0.5 * sp.identity(n)  # same pattern, indefinite: a numeric factorization only
    again = ldlt(_upper(shifted), ldl)
    assert again is ldl
    y = again.solve(b)
    assert np.max(np.abs(shifted @ y - b)) < 1e-8 * np.max(np.abs(b))
    assert again.inertia()[1] == int(np.sum(_eigenvalues(M) < 0.5))


def test_a_new_pattern_gets_a_new_analysis(backend: str) -> None:
    a = _laplacian(M)
    old = ldlt(_upper(a))
    other = _laplacian(M) + sp.diags(np.ones(M * M - 1), 1) * 0.1 + sp.diags(np.ones(M * M - 1), -1) * 0.1
    other = sp.csc_matrix(other + sp.diags(np.ones(M * M - M - 1), M + 1) * 0.05
                          + sp.diags(np.ones(M * M - M - 1), -(M + 1)) * 0.05)
    new = ldlt(_upper(other), old)
    b = np.ones(M * M)
    assert new is not old
    assert np.max(np.abs(other @ new.solve(b) - b)) < 1e-9


def test_a_singular_matrix_raises_as_a_zero_pivot(backend: str) -> None:
    """The free chain's stiffness (a rigid translation): every code says zero pivot, so the
    Newton step falls back to pivoting LU and the verdict to spectrum slicing."""
    n = M * M
    k = sp.diags([-np.ones(n - 1), np.r_[1.0, 2 * np.ones(n - 2), 1.0], -np.ones(n - 1)], [-1, 0, 1])
    with pytest.raises(Exception):  # noqa: B017, PT011 - qdldl and PARDISO raise their own types
        ldlt(_upper(k))


def test_openblas_gives_pardiso_the_cores() -> None:
    """Once PARDISO has factored, OpenBLAS runs on one thread (its idle threads spun against PARDISO's:
    cable-net-100 took 476 ms instead of 325 ms)."""
    from threadpoolctl import threadpool_info

    ldlt(_upper(_laplacian(M)))
    openblas = [pool for pool in threadpool_info() if pool["internal_api"] == "openblas"]
    assert openblas
    assert all(pool["num_threads"] == 1 for pool in openblas)


def test_after_a_zero_pivot_the_next_matrix_of_the_pattern_still_factors(backend: str) -> None:
    """Spectrum slicing nudges a shift that hit an eigenvalue and factors again on the same analysis:
    the failed factorization must not spoil the next one (qdldl keeps nothing usable behind it)."""
    a = _laplacian(M)
    ldl = ldlt(_upper(a))
    zero = _upper(a)
    zero.data[:] = 0.0  # the same pattern, every pivot zero
    try:  # PARDISO and a fresh qdldl raise; a qdldl refactorization shows it in its pivots
        broken = ldlt(zero, ldl)
    except Exception:  # noqa: BLE001
        broken = None
    assert broken is None or broken.inertia()[0] < M * M
    b = np.ones(M * M)
    again = ldlt(_upper(a), ldl)
    assert np.max(np.abs(a @ again.solve(b) - b)) < 1e-9
