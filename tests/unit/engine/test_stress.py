"""Property-based stress tests: random networks and extreme values, every result honest."""

from __future__ import annotations

import time

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.engine.network import build_network
from core.engine.solver import SolverOptions, Status, solve
from tests.support.check import assert_equilibrium

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
BOUND = SolverOptions(max_iterations=20_000, max_seconds=5.0)


@st.composite
def networks(draw):
    n = draw(st.integers(4, 24))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    shape = draw(st.sampled_from(["blob", "long", "clustered"]))
    x = rng.standard_normal((n, 3))
    if shape == "long":
        x[:, 0] *= 50.0  # long thin network
    if shape == "clustered":
        x[n // 2:] = x[0] + 1e-7 * rng.standard_normal((n - n // 2, 3))  # near-coincident nodes
    m = draw(st.integers(n, 3 * n))
    edges = []
    for k in range(m):
        i = k % n
        j = int(rng.integers(0, n - 1))
        edges.append((i, j if j < i else j + 1))
    edges = np.array(edges)
    length = np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1)
    length = np.maximum(length, 1e-6)
    cable = rng.random(m) < draw(st.floats(0.3, 0.9))
    ratio = 10.0 ** draw(st.floats(-3, 7))
    ea = np.where(cable, 1e3, 1e3 * ratio)
    stretch = np.where(cable, rng.uniform(0.7, 1.0, m), rng.uniform(1.0, draw(st.floats(1.0, 3.0)), m))
    fixed = np.zeros((n, 3), bool)
    fixed[rng.choice(n, size=draw(st.integers(0, n // 2)), replace=False)] = True
    loads = np.zeros((n, 3))
    if draw(st.booleans()):
        loads = draw(st.sampled_from([1.0, 1e3, 1e8])) * rng.standard_normal((n, 3))
    ground = draw(st.booleans())
    if ground:
        x[:, 2] -= x[:, 2].min()
    return build_network(nodes=x, edges=edges, is_cable=cable, rest_length=length * stretch,
                         ea=ea, fixed=fixed, loads=loads, ground=ground)


@SETTINGS
@given(net=networks())
def test_every_solve_ends_honestly(net) -> None:
    t0 = time.perf_counter()
    res = solve(net, options=BOUND)
    elapsed = time.perf_counter() - t0
    assert elapsed < 60.0
    assert res.iterations <= BOUND.max_iterations
    assert isinstance(res.status, Status)
    for arr in (res.nodes, res.forces, res.lengths):
        assert np.all(np.isfinite(arr))
    assert np.isfinite(res.residual_abs) and np.isfinite(res.residual_rel)
    assert res.message
    if res.status is Status.CONVERGED:
        assert res.residual_rel <= BOUND.tolerance
        assert_equilibrium(net, res, BOUND.tolerance)
        assert res.min_stiffness_eigenvalue is not None and np.isfinite(res.min_stiffness_eigenvalue)
    else:
        assert res.stable is not True
    slack = net.is_cable & (res.lengths < net.rest_length)
    assert np.all(res.forces[slack] == 0.0)
