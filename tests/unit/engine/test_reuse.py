"""What a warm solve reuses (issue 35, item 3) changes no number: the tangent's cached structure serves another
network of the same topology with its own values, an idle factorization refactored gives the fresh one's
solution, and the compiled Lanczos run finds the smallest eigenvalue that a dense eigensolver (LAPACK) finds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from benchmarks.networks import cable_net
from core.engine import linsolve, stability, tangent
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import Assembler


def _dofs(net):  # type: ignore[no-untyped-def]
    free = net.free.reshape(-1)
    return np.where(free, np.cumsum(free) - 1, -1)


def test_a_cached_structure_fills_each_networks_own_tangent() -> None:
    net, _, _ = cable_net(8, rise=1.0)
    other = replace(net, ea=net.ea * np.linspace(0.5, 2.0, net.n_members), rest_length=net.rest_length * 0.97)
    x = net.nodes + 0.01 * np.random.default_rng(3).standard_normal(net.nodes.shape) * net.free
    ours = Assembler(other, _dofs(other))  # the structure net's would have: shared
    assert ours._indices is Assembler(net, _dofs(net))._indices
    tangent.clear_patterns()
    fresh = Assembler(other, _dofs(other))
    assert fresh._indices is not ours._indices
    np.testing.assert_array_equal(ours.upper(x)[2], fresh.upper(x)[2])
    assert not np.array_equal(ours.upper(x)[2], Assembler(net, _dofs(net)).upper(x)[2])


def test_an_idle_factorization_solves_as_a_fresh_one() -> None:
    net, _, _ = cable_net(10, rise=2.0)
    res = solve(net, options=SolverOptions(tolerance=1e-9))
    asm = Assembler(net, _dofs(net))
    upper = asm.matrix(asm.upper(res.nodes)[2])
    rhs = np.random.default_rng(0).standard_normal(asm.n)
    first = linsolve.SymmetricSolver()
    expected = first.solve(upper, rhs, asm.key, asm)
    del first  # its factorization goes idle on the structure
    assert asm.idle
    second = linsolve.SymmetricSolver()
    scaled = asm.matrix(2.0 * upper.data)
    got = second.solve(scaled, rhs, asm.key, asm)  # on the idle analysis, refactored with other numbers
    assert not asm.idle
    assert got is not None and expected is not None
    np.testing.assert_allclose(got, 0.5 * expected, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_compiled_lanczos_finds_lapacks_smallest_eigenvalue(seed: int) -> None:
    """A random symmetric positive definite matrix with a spread spectrum, and the tridiagonal helper against
    numpy's eigh on random tridiagonals."""
    rng = np.random.default_rng(seed)
    n = 120
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    eig = np.sort(rng.uniform(1.0, 50.0, n))
    eig[0] = 0.3 + seed  # stands apart from the rest
    k = (q * eig) @ q.T
    k = 0.5 * (k + k.T)
    import scipy.sparse as sp

    ldl = linsolve._Qdldl(sp.triu(sp.csc_matrix(k), format="csc"))
    lower, d, perm = ldl.factors()
    top = stability._ldl_lanczos(lower.indptr.astype(np.int64), lower.indices.astype(np.int64), lower.data, d,
                                 perm.astype(np.int64), stability._start(n), 40, stability.EIG_TOL)
    assert 1.0 / top == pytest.approx(sla.eigvalsh(k, subset_by_index=[0, 0])[0], rel=1e-10)
    # the same iteration on any factorization's solves (PARDISO's), in Python
    assert stability._solve_lanczos(ldl.solve, stability._start(n), 40, stability.EIG_TOL) == pytest.approx(
        top, rel=1e-12)
    diag, off = rng.standard_normal(9), rng.standard_normal(8)
    theta, last = stability._tridiagonal_top(diag, off)
    vals, vecs = np.linalg.eigh(np.diag(diag) + np.diag(off, 1) + np.diag(off, -1))
    assert theta == pytest.approx(vals[-1], rel=1e-13)
    assert abs(last) == pytest.approx(abs(vecs[-1, -1]), rel=1e-8)


def test_the_stability_verdict_is_the_same_with_and_without_reuse() -> None:
    net, _, _ = cable_net(12, rise=2.0)
    opts = SolverOptions(tolerance=1e-9)
    with_reuse = solve(net, options=opts)
    saved = tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS
    try:
        tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS = 0, 0, 0
        tangent.clear_patterns()
        without = solve(net, options=opts)
    finally:
        tangent.PATTERN_CACHE, linsolve.IDLE_FACTORS, stability.LANCZOS_STEPS = saved
    np.testing.assert_array_equal(with_reuse.nodes, without.nodes)
    assert with_reuse.stable is without.stable is True
    assert with_reuse.min_stiffness_eigenvalue == pytest.approx(without.min_stiffness_eigenvalue, rel=1e-10)


@pytest.mark.parametrize("tolerance", [1e-6, 1e-12])
def test_chord_steps_reach_the_tolerance_with_fewer_factorizations_and_the_same_form(monkeypatch, tolerance) -> None:  # type: ignore[no-untyped-def]
    """In Newton's quadratic range the last step's factorization serves the next (``newton.CHORD_FROM``): the
    polish ends within the tolerance at the form plain Newton finds, with fewer numeric factorizations."""
    from core.engine import newton

    net, lift, _ = cable_net(16, rise=2.0)
    factorizations = []
    original = linsolve.SymmetricSolver._factor

    def counted(self, *args, **kwargs):  # type: ignore[no-untyped-def]
        factorizations.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(linsolve.SymmetricSolver, "_factor", counted)
    options = SolverOptions(tolerance=tolerance, perturbation=lift, compute_stability=False)
    chord = solve(net, options=options)
    with_chord = len(factorizations)
    monkeypatch.setattr(newton, "CHORD_FROM", 0.0)
    factorizations.clear()
    plain = solve(net, options=options)
    assert chord.status.value == plain.status.value == "converged"
    assert chord.residual_rel <= tolerance and plain.residual_rel <= tolerance
    assert with_chord < len(factorizations), (with_chord, len(factorizations))
    # both within the tolerance of one equilibrium: their distance is of the order of the tolerance's step
    span = float(np.ptp(plain.nodes, axis=0).max())
    assert float(np.abs(chord.nodes - plain.nodes).max()) <= max(10 * tolerance, 1e-11) * span
