"""Every way a solve can end says so, and never returns NaN."""

from __future__ import annotations

import numpy as np
import pytest

from core.engine.network import NetworkError, build_network
from core.engine.solver import SolverOptions, Status, solve
from tests.support.references import prism


def _finite(res) -> None:
    for arr in (res.nodes, res.forces, res.lengths):
        assert np.all(np.isfinite(arr))
    assert np.isfinite(res.residual_abs) and np.isfinite(res.residual_rel)


def test_unsupported_network_under_load_is_a_mechanism() -> None:
    ref = prism(3)
    loads = np.zeros((6, 3))
    loads[:, 2] = -5.0
    net = build_network(nodes=ref["nodes"], edges=ref["edges"], is_cable=ref["is_cable"],
                        rest_length=ref["rest_length"], ea=ref["ea"], loads=loads)
    res = solve(net)
    assert res.status is Status.MECHANISM
    assert "translation along z" in res.message
    _finite(res)


def test_pendulum_swing_is_resisted_by_tension_not_deflated() -> None:
    """A string pushed toward its pin swings through to hang the other way (T = 10 N, L = 1.01 m);
    its free swing about the pin is a rigid motion the supports leave open, yet the tension
    stiffens it: the smallest eigenvalue is the geometric stiffness T / L."""
    net = build_network(nodes=[[0, 0, 0], [1, 0, 0]], edges=[[0, 1]], is_cable=True,
                        rest_length=1.0, ea=1e3, fixed=[[1, 1, 1], [0, 0, 0]],
                        loads=[[0, 0, 0], [-10.0, 0, 0]])
    res = solve(net)
    assert res.status is Status.CONVERGED, res.message
    assert res.nodes[1, 0] == pytest.approx(-1.01, rel=1e-12)
    assert res.min_stiffness_eigenvalue == pytest.approx(10.0 / 1.01, rel=1e-9)


def test_load_no_reasonable_stretch_can_carry_diverges() -> None:
    """10^9 N on a 1 N cable: equilibrium would need a stretch of 10^9 lengths."""
    net = build_network(nodes=[[0, 0, 0], [1, 0, 0]], edges=[[0, 1]], is_cable=True,
                        rest_length=1.0, ea=1.0, fixed=[[1, 1, 1], [0, 1, 1]],
                        loads=[[0, 0, 0], [1e9, 0, 0]])
    res = solve(net)
    assert res.status is Status.DIVERGED, res.message
    assert "cannot be resisted" in res.message
    _finite(res)


def test_iteration_budget_is_reported() -> None:
    ref = prism(4)
    net = build_network(nodes=ref["nodes"] * 1.3, edges=ref["edges"], is_cable=ref["is_cable"],
                        rest_length=ref["rest_length"], ea=ref["ea"])
    res = solve(net, options=SolverOptions(max_iterations=3, newton=False))
    assert res.status is Status.MAX_ITERATIONS
    assert res.iterations == 3
    assert "did not converge" in res.message
    _finite(res)


def test_isolated_free_node_is_invalid_input() -> None:
    net = build_network(nodes=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], edges=[[0, 1]], is_cable=True,
                        rest_length=1.0, ea=1e3, fixed=[[1, 1, 1], [1, 1, 1], [0, 0, 0]])
    res = solve(net)
    assert res.status is Status.INVALID_INPUT
    assert "node 2" in res.message


def test_bad_options_are_invalid_input() -> None:
    net = build_network(nodes=[[0, 0, 0], [1, 0, 0]], edges=[[0, 1]], is_cable=True,
                        rest_length=1.0, ea=1e3, fixed=[[1, 1, 1], [0, 1, 1]])
    res = solve(net, options=SolverOptions(tolerance=-1.0, perturbation=[[0, 0]]))
    assert res.status is Status.INVALID_INPUT
    assert "solver.tolerance" in res.message and "solver.perturbation" in res.message


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        (dict(edges=[[0, 5]]), "members[0].j"),
        (dict(edges=[[1, 1]]), "members[0]"),
        (dict(rest_length=[-1.0]), "members[0].rest_length"),
        (dict(ea=[0.0]), "members[0].ea"),
        (dict(nodes=[[0, 0, 0], [np.nan, 0, 0]]), "nodes[1]"),
    ],
)
def test_network_rules_name_the_field(kwargs: dict, field: str) -> None:
    base = dict(nodes=[[0, 0, 0], [1, 0, 0]], edges=[[0, 1]], is_cable=[True], rest_length=[1.0],
                ea=[1.0])
    base.update(kwargs)
    with pytest.raises(NetworkError) as info:
        build_network(**base)
    assert info.value.field == field


def test_initial_velocity_is_an_explicit_option() -> None:
    """The seed's upward momentum: with the same start, a push up picks the upper of two
    mirror-image equilibria of a shallow two-bar arch (snap-through pair)."""
    nodes = [[-1, 0, 0], [0, 0, 0.0], [1, 0, 0]]
    fixed = [[1, 1, 1], [1, 1, 0], [1, 1, 1]]
    common = dict(nodes=nodes, edges=[[0, 1], [1, 2]], is_cable=False, rest_length=1.1, ea=1e4,
                  fixed=fixed)
    net = build_network(**common)
    up = solve(net, options=SolverOptions(initial_velocity=[0, 0, 1e-3]))
    down = solve(net, options=SolverOptions(initial_velocity=[0, 0, -1e-3]))
    assert up.converged and down.converged
    expected = np.sqrt(1.1**2 - 1.0)
    assert up.nodes[1, 2] == pytest.approx(expected, rel=1e-9)
    assert down.nodes[1, 2] == pytest.approx(-expected, rel=1e-9)
    lifted = solve(net, options=SolverOptions(perturbation=[0, 0, 0.01]))
    assert lifted.nodes[1, 2] == pytest.approx(expected, rel=1e-9)


def test_newton_falls_back_to_pivoting_lu_when_ldl_breaks_down(monkeypatch) -> None:
    import core.engine.linsolve as linsolve_module

    class Broken:
        def __init__(self, *args, **kwargs):
            raise ValueError("zero pivot")

    monkeypatch.setattr(linsolve_module.qdldl, "Solver", Broken)
    ref = prism(4)
    net = build_network(nodes=ref["nodes"] * 1.02, edges=ref["edges"], is_cable=ref["is_cable"],
                        rest_length=ref["rest_length"], ea=ref["ea"])
    res = solve(net, options=SolverOptions(compute_stability=False))
    assert res.converged and res.newton_iterations > 0
    np.testing.assert_allclose(res.forces, ref["force"], rtol=1e-7)
