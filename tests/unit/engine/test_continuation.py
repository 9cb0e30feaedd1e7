"""The stiffness continuation of the relaxation (core.engine.solver._stiffness_ladder): only for nets of
linear cables, whose energy is convex, and there it must end in the equilibrium the plain relaxation
finds, in fewer steps."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchmarks.networks import cable_net, hanging_net, prism_tower
from core.engine import solver as solver_module
from core.engine.mechanics import member_state
from core.engine.solver import SolverOptions, solve


def _options(lift: np.ndarray) -> SolverOptions:
    return SolverOptions(tolerance=1e-9, perturbation=lift, max_iterations=10**7)


def test_a_hanging_net_of_stiff_cables_is_softened_a_thousand_times_first() -> None:
    net, lift, _ = hanging_net(20)
    x = net.nodes + lift
    assert solver_module._stiffness_ladder(net, x) == pytest.approx([1000.0, 100.0, 10.0])


def test_nets_that_do_not_qualify_have_no_ladder() -> None:
    prestressed, lift, _ = cable_net(12)  # cables drawn at 0.9 of their spacing: strained 11 % at the start
    assert solver_module._stiffness_ladder(prestressed, prestressed.nodes + lift) == []
    tower, lift, _ = prism_tower(2, 3)  # struts: a non-convex energy
    assert solver_module._stiffness_ladder(tower, tower.nodes + lift) == []
    weightless = dataclasses.replace(hanging_net(12)[0], loads=np.zeros((144, 3)))
    assert solver_module._stiffness_ladder(weightless, weightless.nodes) == []


@pytest.mark.slow
def test_the_continuation_ends_where_the_plain_relaxation_does(monkeypatch: pytest.MonkeyPatch) -> None:
    net, lift, _ = hanging_net(20)
    fast = solve(net, options=_options(lift))
    monkeypatch.setattr(solver_module, "_stiffness_ladder", lambda *_: [])
    plain = solve(net, options=_options(lift))
    assert fast.converged and plain.converged
    assert np.max(np.linalg.norm(fast.nodes - plain.nodes, axis=1)) < 1e-6
    assert fast.iterations < plain.iterations / 3  # measured: 2,508 against 16,315 relaxation steps
    assert fast.stable


def test_the_corners_carry_the_whole_weight() -> None:
    """Statics, whatever the path: the four corner supports' vertical reactions add up to the net's
    weight, and each carries a quarter of it (the net's symmetry)."""
    net, lift, _ = hanging_net(20)
    res = solve(net, options=_options(lift))
    _, _, forces = member_state(net, res.nodes)
    d = res.nodes[net.edges[:, 1]] - res.nodes[net.edges[:, 0]]
    pull = forces[:, None] * d / np.linalg.norm(d, axis=1)[:, None]
    on_node = net.loads.copy()  # what the members and the loads apply to each node; a support takes the rest
    np.add.at(on_node, net.edges[:, 0], pull)
    np.add.at(on_node, net.edges[:, 1], -pull)
    reaction = -on_node
    corners = np.flatnonzero(net.fixed.all(axis=1))
    weight = -float(net.loads[:, 2].sum())
    assert len(corners) == 4
    assert float(reaction[corners, 2].sum()) == pytest.approx(weight, rel=1e-8)
    assert reaction[corners, 2] == pytest.approx(np.full(4, weight / 4), rel=1e-6)
