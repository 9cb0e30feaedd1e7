"""Networks whose tension-only members all start slack: a chain drawn straight, a
net drawn flat, each with rest lengths longer than drawn. Their equilibrium is unique; the engine
must find it from there, as the closed form and an independent minimizer do."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from core.engine.network import build_network
from core.engine.solver import SolverOptions, Status, solve
from tests.support.check import assert_equilibrium
from tests.support.references import hanging_chain


@pytest.mark.parametrize(("n_links", "ea", "weight"), [(10, 1e5, 100.0), (50, 1e6, 1.0), (200, 1e5, 10.0)])
def test_a_chain_drawn_straight_with_longer_links_hangs_as_irvine_says(n_links: int, ea: float, weight: float) -> None:
    span = 8.0
    link = 1.05 * span / n_links
    ref = hanging_chain(n_links=n_links, span=span, link=link, weight=weight, ea=ea)
    n = n_links + 1
    start = np.c_[np.linspace(0, span, n), np.zeros(n), np.zeros(n)]
    fixed = np.zeros((n, 3), bool)
    fixed[[0, -1]] = True
    loads = np.zeros((n, 3))
    loads[1:-1, 2] = -weight
    net = build_network(nodes=start, edges=np.c_[np.arange(n - 1), np.arange(1, n)], is_cable=True,
                        rest_length=link, ea=ea, fixed=fixed, loads=loads)
    res = solve(net, options=SolverOptions(tolerance=1e-10))
    assert res.status is Status.CONVERGED, res.message
    np.testing.assert_allclose(res.nodes, ref["nodes"], atol=1e-8 * span)
    np.testing.assert_allclose(res.forces, ref["force"], rtol=1e-7)
    assert_equilibrium(net, res, 1e-10)


def _energy(z: np.ndarray, x: np.ndarray, free: np.ndarray, edges: np.ndarray, rest: float, ea: float,
            loads: np.ndarray) -> tuple[float, np.ndarray]:
    """Total potential energy of a tension-only net and its gradient (a cable stores
    EA (L - L0)^2 / (2 L0) when longer than L0, nothing when slack)."""
    y = x.copy()
    y[free] = z.reshape(-1, 3)
    d = y[edges[:, 1]] - y[edges[:, 0]]
    length = np.linalg.norm(d, axis=1)
    stretch = np.maximum(length - rest, 0.0)
    energy = float(np.sum(ea * stretch**2 / (2 * rest)) - np.sum(loads * y))
    t = ea * stretch / rest
    g = np.zeros_like(y)
    f = (t / length)[:, None] * d
    np.add.at(g, edges[:, 1], f)
    np.add.at(g, edges[:, 0], -f)
    g -= loads
    return energy, g[free].ravel()


def test_a_net_drawn_flat_with_longer_cables_sags_to_the_minimum_of_its_energy() -> None:
    """A 7 x 7 square grid of cables, its edge pinned, drawn flat with cables 5 % longer than drawn,
    a weight at each inner node: the engine's form against scipy's L-BFGS-B on the total potential
    energy (a different algorithm on a different formulation)."""
    k, size, ea, weight = 7, 4.0, 2e4, 5.0
    xs, ys = np.meshgrid(np.linspace(0, size, k), np.linspace(0, size, k), indexing="ij")
    x = np.c_[xs.ravel(), ys.ravel(), np.zeros(k * k)]
    idx = np.arange(k * k).reshape(k, k)
    edges = np.array([(idx[i, j], idx[i + 1, j]) for i in range(k - 1) for j in range(k)]
                     + [(idx[i, j], idx[i, j + 1]) for i in range(k) for j in range(k - 1)])
    rest = 1.05 * size / (k - 1)
    edge_nodes = np.zeros(k * k, bool)
    edge_nodes[idx[0]] = edge_nodes[idx[-1]] = edge_nodes[idx[:, 0]] = edge_nodes[idx[:, -1]] = True
    loads = np.zeros((k * k, 3))
    loads[~edge_nodes, 2] = -weight
    net = build_network(nodes=x, edges=edges, is_cable=True, rest_length=rest, ea=ea,
                        fixed=np.repeat(edge_nodes[:, None], 3, axis=1), loads=loads)
    res = solve(net, options=SolverOptions(tolerance=1e-10))
    assert res.status is Status.CONVERGED, res.message
    free = ~edge_nodes
    start = x[free].ravel() + np.tile([0.0, 0.0, -0.5], int(free.sum()))  # a start below, all taut
    peer = minimize(_energy, start, args=(x, free, edges, rest, ea, loads), jac=True, method="L-BFGS-B",
                    options={"maxiter": 20_000, "ftol": 1e-15, "gtol": 1e-11})
    assert peer.success, peer.message
    np.testing.assert_allclose(res.nodes[free].ravel(), peer.x, atol=1e-6)
    assert res.nodes[:, 2].min() < -0.5  # it did sag, and far
    assert_equilibrium(net, res, 1e-10)


@pytest.mark.slow
def test_max_seconds_bounds_a_large_solve() -> None:
    """A 180,000-member net given a safety cap of half a second stops there with its own status,
    ``timeout`` (not a result: where it stopped depends on the host's speed), within a small multiple
    of it (the clock is read every ~2e7 member-steps, not every 2,000 steps), and skips the
    stability check."""
    k = 300
    xs, ys = np.meshgrid(np.linspace(0, 10, k), np.linspace(0, 10, k), indexing="ij")
    x = np.c_[xs.ravel(), ys.ravel(), np.zeros(k * k)]
    idx = np.arange(k * k).reshape(k, k)
    edges = np.vstack([np.c_[idx[:-1].ravel(), idx[1:].ravel()], np.c_[idx[:, :-1].ravel(), idx[:, 1:].ravel()]])
    rim = np.zeros(k * k, bool)
    rim[idx[0]] = rim[idx[-1]] = rim[idx[:, 0]] = rim[idx[:, -1]] = True
    loads = np.zeros((k * k, 3))
    loads[~rim, 2] = -1.0
    net = build_network(nodes=x, edges=edges, is_cable=True, rest_length=0.99 * 10 / (k - 1), ea=1e4,
                        fixed=np.repeat(rim[:, None], 3, axis=1), loads=loads)
    res = solve(net, options=SolverOptions(max_seconds=0.5))
    assert res.status is Status.TIMEOUT and "safety cap of 0.5 s" in res.message
    assert res.solve_ms < 8_000 and res.stable is None


def test_newton_converges_with_nodes_that_only_slack_knit_holds() -> None:
    """A pretensioned, loaded net with a patch hanging off it by slack members only (a refined
    membrane's wrinkled part, weightless: no force on it, so it may sit anywhere). The tangent is
    singular at the patch. Newton alone, from near the equilibrium, still converges (the diagonal
    floor keeps the patch's step bounded) and leaves the patch where it was; the net's nodes are
    where the same net without the patch puts them."""
    from core.engine.newton import newton_polish

    m = 8
    g = np.linspace(0.0, 4.0, m)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    base = np.c_[xx.reshape(-1), yy.reshape(-1), np.zeros(m * m)]
    idx = np.arange(m * m).reshape(m, m)
    edges = np.vstack([np.c_[idx[:-1, :].reshape(-1), idx[1:, :].reshape(-1)],
                       np.c_[idx[:, :-1].reshape(-1), idx[:, 1:].reshape(-1)]])
    fixed = np.zeros((m * m, 3), bool)
    fixed[np.r_[idx[0], idx[-1], idx[:, 0], idx[:, -1]]] = True
    loads = np.zeros((m * m, 3))
    loads[~fixed[:, 2], 2] = -20.0
    rest = 0.9 * 4.0 / (m - 1)
    plain = build_network(nodes=base, edges=edges, is_cable=True, rest_length=rest, ea=1e5, fixed=fixed, loads=loads)
    ref = solve(plain, options=SolverOptions(tolerance=1e-11))
    assert ref.converged
    # the patch: three nodes above the middle, joined to each other and to the net by members twice too long
    patch = np.array([[1.9, 1.9, 0.3], [2.1, 1.9, 0.3], [2.0, 2.1, 0.3]])
    mid = idx[m // 2, m // 2]
    extra = np.array([[m * m, m * m + 1], [m * m + 1, m * m + 2], [m * m + 2, m * m], [mid, m * m]])
    nodes = np.vstack([base, patch])
    rest_all = np.r_[np.full(len(edges), rest), 2 * np.linalg.norm(nodes[extra[:, 1]] - nodes[extra[:, 0]], axis=1)]
    net = build_network(nodes=nodes, edges=np.vstack([edges, extra]), is_cable=True, rest_length=rest_all, ea=1e5,
                        fixed=np.r_[fixed, np.zeros((3, 3), bool)], loads=np.r_[loads, np.zeros((3, 3))])
    start = np.vstack([ref.nodes + 0.02 * np.where(plain.free, 1.0, 0.0), patch])
    out = newton_polish(net, start, tol_rel=1e-10, max_iter=50)
    assert out.converged, out.reason
    np.testing.assert_allclose(out.x[:m * m], ref.nodes, atol=1e-7)
    np.testing.assert_allclose(out.x[m * m:], patch, atol=1e-6)
