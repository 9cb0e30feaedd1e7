"""The stability verdict without dense matrices: spectrum slicing by LDL^T inertia
and shift-invert Lanczos, against a dense eigensolver on the same matrices, and never a dense
eigen-solve on a network of more than DENSE_LIMIT unknowns."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

from benchmarks.networks import cable_net, prism_tower
from core.engine import stability as stability_module
from core.engine.solver import SolverOptions, solve


def _laplacian(n: int) -> sp.csc_matrix:
    """The 2-D grid Laplacian of n x n points (eigenvalues 4 sin^2 terms, all positive)."""
    one = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    return sp.csc_matrix(sp.kron(one, sp.identity(n)) + sp.kron(sp.identity(n), one))


@pytest.mark.parametrize("shift", [0.0, 0.05, 1.0, 3.0])
def test_spectrum_slicing_finds_the_smallest_eigenvalue(shift: float) -> None:
    """Positive definite (shift 0), slightly indefinite (0.05: a few negative eigenvalues near zero)
    and strongly indefinite (1 and 3): the smallest eigenvalue, as a dense solver finds it."""
    k = sp.csc_matrix(_laplacian(14) - shift * sp.identity(196))
    dense = float(sla.eigvalsh(k.toarray())[0])
    found = stability_module._sliced_min_eigenvalue(k, float(np.abs(k.diagonal()).max()), 196)
    assert found == pytest.approx(dense, rel=1e-7, abs=1e-10)


def test_a_singular_matrix_is_found_singular() -> None:
    """A free chain's stiffness (a zero eigenvalue: the rigid translation)."""
    n = 120
    k = sp.csc_matrix(sp.diags([-np.ones(n - 1), np.r_[1.0, 2 * np.ones(n - 2), 1.0], -np.ones(n - 1)], [-1, 0, 1]))
    found = stability_module._sliced_min_eigenvalue(k, 2.0, n)
    assert abs(found) < 1e-8


@pytest.mark.parametrize("make", [lambda: cable_net(12), lambda: prism_tower(8, 4)])
def test_no_dense_eigen_solve_above_the_limit(make, monkeypatch: pytest.MonkeyPatch) -> None:
    """A cable net (positive definite) and a tower of prisms: the verdict of the whole network, with
    every dense eigen-solver made to fail; the same verdict and eigenvalue as the dense route gives."""
    net, lift, _ = make()
    opts = SolverOptions(perturbation=lift)
    assert 3 * net.n_nodes > stability_module.DENSE_LIMIT
    monkeypatch.setattr(stability_module, "DENSE_LIMIT", 10**6)
    dense = solve(net, options=opts)
    monkeypatch.undo()

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("a dense eigen-solve")

    monkeypatch.setattr(stability_module.sla, "eigvalsh", refuse)
    monkeypatch.setattr(np.linalg, "eigvalsh", refuse)
    sparse = solve(net, options=opts)
    assert sparse.converged and dense.converged
    assert sparse.stable == dense.stable is True
    assert sparse.min_stiffness_eigenvalue == pytest.approx(dense.min_stiffness_eigenvalue, rel=1e-6)


def _free_chain(stiff: np.ndarray) -> sp.csc_matrix:
    """The stiffness of a free chain of springs ``stiff`` (one zero eigenvalue: the rigid translation)."""
    n = len(stiff) + 1
    d = np.zeros(n)
    d[:-1] += stiff
    d[1:] += stiff
    return sp.csc_matrix(sp.diags([-stiff, d, -stiff], [-1, 0, 1]))


def test_a_free_piece_is_judged_on_its_deformations() -> None:
    """The rigid translation of a free chain left out, the smallest eigenvalue is the path graph's
    first non-zero one, 2 - 2 cos(pi / n) (the path Laplacian's spectrum, 2 - 2 cos(k pi / n))."""
    n = 150
    k = _free_chain(np.ones(n - 1))
    mode = np.full((n, 1), 1.0 / np.sqrt(n))
    found = stability_module._sparse_min_eigenvalue(k, mode, 2.0, n)
    assert found == pytest.approx(2.0 - 2.0 * np.cos(np.pi / n), rel=1e-7)


def test_a_free_piece_with_stiff_contacts_against_a_dense_solver() -> None:
    """Springs a million times stiffer than the rest (contact penalties, where Lanczos for the smallest
    eigenvalue crawled): the dense solver's second eigenvalue. A billion times stiffer, the smallest
    deformation eigenvalue is below round-off of the scale: found singular, not stable."""
    rng = np.random.default_rng(3)
    for contrast in (1e6, 1e9):
        stiff = rng.uniform(0.5, 2.0, 59)
        stiff[::17] *= contrast
        k = _free_chain(stiff)
        n = k.shape[0]
        mode = np.full((n, 1), 1.0 / np.sqrt(n))
        dense = sla.eigvalsh(k.toarray())
        assert abs(dense[0]) < 1e-6 * dense[-1]  # the translation
        scale = float(k.diagonal().max())
        found = stability_module._sparse_min_eigenvalue(k, mode, scale, n)
        if dense[1] > stability_module.ROUNDOFF * scale:
            assert contrast == 1e6
            assert found == pytest.approx(dense[1], rel=1e-6)
        else:
            assert contrast == 1e9
            assert abs(found) <= stability_module.ROUNDOFF * scale


@pytest.mark.parametrize("m", [10, 30])
def test_a_flat_prestressed_net_has_the_closed_form_smallest_eigenvalue(m: int) -> None:
    """A flat square net of m x m nodes, its boundary fixed, every cable at T = EA (1/0.9 - 1) and no
    load: it starts in equilibrium. Out of its plane only the prestress holds it, with stiffness T/L on
    the Dirichlet grid Laplacian of the (m-2)^2 inner nodes, whose smallest eigenvalue is
    8 sin^2(pi / (2 (m - 1))) (LeVeque, Finite Difference Methods for ODEs and PDEs, 2007, section 3.4);
    in its plane EA/L0 adds to it, far stiffer. m = 10 takes qdldl (192 unknowns), m = 30 PARDISO
    (2,352, at least PARDISO_MIN_DOF where it is installed). The eigenvalue comes from shift-invert Lanczos
    at a Ritz tolerance of EIG_TOL: a Rayleigh quotient, good to far more digits than that."""
    ea, span = 1.0e5, 10.0
    net, lift, _ = cable_net(m, span=span, prestress=0.9, ea=ea, load=0.0)
    res = solve(net, options=SolverOptions(perturbation=lift))
    spacing = span / (m - 1)
    tension = ea * (1.0 / 0.9 - 1.0)
    expected = tension / spacing * 8.0 * np.sin(np.pi / (2 * (m - 1))) ** 2
    assert res.converged and res.stable is True
    assert res.min_stiffness_eigenvalue == pytest.approx(expected, rel=1e-10)
