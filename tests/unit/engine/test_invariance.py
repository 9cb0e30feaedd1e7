"""Units and numbering do not change the form."""

from __future__ import annotations

import numpy as np

from benchmarks.networks import petal_shell
from core.engine.network import build_network
from core.engine.solver import SolverOptions, solve
from tests.support.check import assert_equilibrium
from tests.support.references import prism


def _prism_net():
    ref = prism(5)
    rng = np.random.default_rng(7)
    return build_network(nodes=ref["nodes"] + 0.03 * rng.standard_normal((10, 3)), edges=ref["edges"],
                         is_cable=ref["is_cable"], rest_length=ref["rest_length"], ea=ref["ea"])


def test_millimetres_and_metres_give_the_same_form() -> None:
    net = _prism_net()
    metres = solve(net)
    mm = solve(net.scaled(length=1000.0))
    assert metres.converged and mm.converged
    np.testing.assert_allclose(mm.nodes / 1000.0, metres.nodes, atol=1e-9)
    np.testing.assert_allclose(mm.forces, metres.forces, rtol=1e-7)


def test_renumbered_nodes_give_the_same_form() -> None:
    net, lift = petal_shell(1)
    perm = np.random.default_rng(3).permutation(net.n_nodes)
    a = solve(net, options=SolverOptions(perturbation=lift, compute_stability=False))
    b = solve(net.renumbered(perm), options=SolverOptions(perturbation=lift[np.argsort(perm)],
                                                          compute_stability=False))
    assert a.converged and b.converged, (a.message, b.message)
    np.testing.assert_allclose(b.nodes[perm], a.nodes, atol=1e-7)
    np.testing.assert_allclose(b.forces, a.forces, rtol=1e-6, atol=1e-6 * np.abs(a.forces).max())
    assert_equilibrium(net, a, 1e-9)


def test_same_input_same_numbers() -> None:
    net, lift = petal_shell(1)
    opts = SolverOptions(perturbation=lift, compute_stability=False)
    a, b = solve(net, options=opts), solve(net, options=opts)
    assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.forces, b.forces)
