"""Struts that bend: the engine's hinge terms against closed-form beam theory.

- A simply supported strut under a mid-span point load P: deflection ``P L^3 / (48 EI)`` and
  moment ``P L / 4`` (any strength-of-materials text, e.g. Gere & Goodno, Mechanics of Materials,
  table G-2); the discrete rod's deflection is ``P L^3 / (48 EI) (1 + 2 / n^2)`` in n segments.
- Euler's buckling load ``pi^2 EI / L^2`` of the same strut (Timoshenko & Gere 1961, Theory of
  Elastic Stability, sec. 2.1): the engine's stability check turns negative past it.
- The beam-column: the same strut under an axial compression P and a mid-span load Q deflects
  ``Q L^3 / (48 EI) * 3 (tan u - u) / u^3`` with ``u = (L / 2) sqrt(P / EI)`` (Timoshenko & Gere,
  sec. 1.3, eq. 1-13).
- The compiled tangent against central differences of the residual, and the relaxation's mass
  bound against the Gershgorin row sums of the hinge tangent.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.engine.elements.hinges import hinge_forces, hinge_moments
from core.engine.mechanics import residual
from core.engine.network import NetworkError, build_network
from core.engine.solver import SolverOptions, Status, solve
from core.engine.stability import stability
from core.engine.tangent import Assembler, energy_state

EI = 5.0  # N m^2: a 14 mm x 1 mm carbon tube has about 90
L = 1.2  # m
EA = 1e7  # N: stiff against its bending at these loads (axial shortening << deflection)
TOL = 1e-7
"""Relative residual: a 3.75 cm segment's strain is known to 3e-15 (1.2 m coordinates in double
precision), 3e-9 of the residual's force floor (a 1e-6 strain); 1e-7 is 1e-6 N of imbalance."""


def _strut(n: int, *, lateral: float = 0.0, axial: float = 0.0, bow: float = 0.0):
    """A pinned-roller strut of n segments along x in the x-z plane (y held everywhere); a
    downward ``lateral`` load at mid-span, an ``axial`` compression at the roller; ``bow`` m of
    initial sine-shaped camber to start from."""
    s = np.linspace(0.0, L, n + 1)
    nodes = np.c_[s, np.zeros(n + 1), bow * np.sin(np.pi * s / L)]
    edges = np.c_[np.arange(n), np.arange(1, n + 1)]
    fixed = np.zeros((n + 1, 3), bool)
    fixed[:, 1] = True
    fixed[0] = True
    fixed[n, 2] = True
    loads = np.zeros((n + 1, 3))
    loads[n // 2, 2] -= lateral
    loads[n, 0] -= axial
    hinges = np.c_[np.arange(n - 1), np.arange(1, n), np.arange(2, n + 1)]
    return build_network(nodes=nodes, edges=edges, is_cable=False, rest_length=L / n, ea=EA, fixed=fixed,
                         loads=loads, hinges=hinges, hinge_ei=EI)


@pytest.mark.parametrize("n", [8, 32])
def test_a_simply_supported_strut_under_a_mid_span_load(n: int) -> None:
    p = 2.0  # N: a small deflection (L / 800)
    res = solve(_strut(n, lateral=p), options=SolverOptions(tolerance=TOL))
    assert res.status is Status.CONVERGED, res.message
    deflection = -res.nodes[n // 2, 2]
    exact = p * L**3 / (48 * EI)
    assert deflection == pytest.approx(exact * (1 + 2 / n**2), rel=2e-3)  # the discrete rod's own value
    assert deflection == pytest.approx(exact, rel=0.035 if n == 8 else 2.5e-3)
    net = _strut(n, lateral=p)
    moment = hinge_moments(res.nodes, net.hinges, net.hinge_stiffness)
    assert moment.max() == pytest.approx(p * L / 4, rel=2e-3)  # at mid-span
    assert res.stable is True


def test_euler_buckling_load_where_the_straight_strut_loses_stability() -> None:
    """The straight strut compressed (its members carrying the load: the geometric stiffness) is
    stable below Euler's load and not above it."""
    n = 32
    pcr = np.pi**2 * EI / L**2
    for ratio, stable in ((0.97, True), (1.03, False)):
        res = solve(_strut(n, axial=ratio * pcr), options=SolverOptions(tolerance=TOL))
        assert res.status is Status.CONVERGED, res.message
        assert np.abs(res.nodes[:, 2]).max() < 1e-9  # straight
        assert res.forces.min() == pytest.approx(-ratio * pcr, rel=1e-6)
        check = stability(_strut(n, axial=ratio * pcr), res.nodes)
        assert check.stable is stable and (check.min_eigenvalue > 0) is stable, (ratio, check)
        assert res.stable is stable


@pytest.mark.parametrize("ratio", [0.3, 0.6])
def test_the_beam_column_amplification_of_a_compressed_strut(ratio: float) -> None:
    n = 32
    pcr = np.pi**2 * EI / L**2
    axial, q = ratio * pcr, 0.5
    res = solve(_strut(n, lateral=q, axial=axial), options=SolverOptions(tolerance=TOL))
    assert res.status is Status.CONVERGED, res.message
    u = 0.5 * L * np.sqrt(axial / EI)
    exact = q * L**3 / (48 * EI) * 3 * (np.tan(u) - u) / u**3
    assert -res.nodes[n // 2, 2] == pytest.approx(exact, rel=5e-3)
    assert 1 / (1 - ratio) == pytest.approx(3 * (np.tan(u) - u) / u**3, rel=0.03)  # the usual 1/(1 - P/Pcr)


def test_the_compiled_tangent_and_forces_match_central_differences() -> None:
    rng = np.random.default_rng(3)
    net = _strut(6, lateral=1.0, axial=3.0, bow=0.05)
    x = net.nodes + 0.01 * rng.standard_normal(net.nodes.shape)
    dof = np.arange(3 * net.n_nodes)
    asm = Assembler(net, dof)
    r, energy, data = asm.upper(x)
    k = asm.full(data).toarray()
    r_vec, _, _ = residual(net, x)
    np.testing.assert_allclose(r, r_vec, rtol=1e-10, atol=1e-9)  # compiled and vectorized forces agree
    h = 1e-6
    numeric = np.zeros_like(k)
    for col in range(k.shape[0]):
        d = np.zeros(k.shape[0])
        d[col] = h
        rp, _, _ = residual(net, x + d.reshape(-1, 3))
        rm, _, _ = residual(net, x - d.reshape(-1, 3))
        numeric[:, col] = -(rp - rm).reshape(-1) / (2 * h)
    np.testing.assert_allclose(k, numeric, atol=1e-5 * np.abs(k).max())
    # the energy's gradient is minus the internal force
    forces, e_h = hinge_forces(x, net.hinges, net.hinge_stiffness)
    _, _, _, e_state = energy_state(net, x)
    assert e_state == pytest.approx(energy)
    d = rng.standard_normal(x.shape) * 1e-6
    de = hinge_forces(x + d, net.hinges, net.hinge_stiffness)[1] - hinge_forces(x - d, net.hinges,
                                                                                 net.hinge_stiffness)[1]
    assert de == pytest.approx(-2 * np.sum(forces * d), rel=1e-5)


def test_the_relaxation_mass_bound_covers_the_hinge_tangent() -> None:
    """The relaxation's per-axis mass of a hinge node, ``6 k (1/|u| + 1/|v|)^2``, is at least the
    Gershgorin row sum of the hinge's own tangent, straight and bent, short and long segments."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        x = rng.standard_normal((3, 3))
        net = build_network(nodes=x, edges=[[0, 1], [1, 2]], is_cable=False, rest_length=1.0, ea=1e-9,
                            hinges=[[0, 1, 2]], hinge_ei=1.0)
        asm = Assembler(net, np.arange(9))
        _, _, data = asm.upper(x)
        kh = asm.full(data).toarray()
        a, b = np.linalg.norm(x[1] - x[0]), np.linalg.norm(x[2] - x[1])
        bound = 6 * net.hinge_stiffness[0] * (1 / a + 1 / b) ** 2
        rows = np.abs(kh).sum(axis=1)
        # the two axial members (EA 1e-9 N) add next to nothing to the rows
        assert rows.max() <= bound * (1 + 1e-6), (rows.max(), bound)


def test_hinges_are_checked_naming_the_field() -> None:
    base = {"nodes": [[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]], "edges": [[0, 1], [1, 2], [2, 3]],
            "is_cable": False, "rest_length": 1.0, "ea": 1.0}
    with pytest.raises(NetworkError, match=r"bending\[0\].nodes.*not joined"):
        build_network(**base, hinges=[[0, 2, 3]], hinge_ei=1.0)
    with pytest.raises(NetworkError, match=r"bending\[1\].ei"):
        build_network(**base, hinges=[[0, 1, 2], [1, 2, 3]], hinge_ei=[1.0, -1.0])
    with pytest.raises(NetworkError, match=r"bending\[0\].nodes.*distinct"):
        build_network(**base, hinges=[[1, 1, 2]], hinge_ei=1.0)
    net = build_network(**base, hinges=[[0, 1, 2]], hinge_ei=3.0)
    assert net.hinge_stiffness[0] == pytest.approx(3.0)  # 2 EI / (1 + 1)
    assert net.renumbered(np.array([3, 2, 1, 0])).hinges.tolist() == [[3, 2, 1]]
    assert net.scaled(length=2.0, force=10.0).hinge_stiffness[0] == pytest.approx(60.0)


def test_a_strongly_bent_beam_column_against_opensees_corotational_beams() -> None:
    """Large deflection (about L / 9) of a strut compressed to 0.5 Pcr and pressed at mid-span:
    knitshell's hinges against OpenSees' corotational elastic beam-columns, 32 segments each.
    They agree within 0.5 % of the deflection (measured: 0.33 % at mid-span, knitshell's the
    larger: the discrete rod's O(1 / n^2) flexibility, 2 / n^2 = 0.2 % on the linear beam;
    OpenSees' cubic elements are exact there)."""
    from tests.support.opensees import strut_opensees

    n = 32
    pcr = np.pi**2 * EI / L**2
    axial, q = 0.5 * pcr, 10.0
    res = solve(_strut(n, lateral=q, axial=axial), options=SolverOptions(tolerance=TOL))
    assert res.status is Status.CONVERGED, res.message
    peer = strut_opensees(n, L, EA, EI, axial, q)
    ours = res.nodes[:, [0, 2]]
    assert -ours[n // 2, 1] > L / 10  # well past small deflections
    np.testing.assert_allclose(ours, peer, atol=5e-3 * abs(peer[n // 2, 1]))
    # and the small-deflection formula is no longer it (the test can tell the two apart)
    u = 0.5 * L * np.sqrt(axial / EI)
    linear = q * L**3 / (48 * EI) * 3 * (np.tan(u) - u) / u**3
    assert abs(-ours[n // 2, 1] - linear) > 0.02 * linear


def test_a_json_problem_names_its_bent_struts() -> None:
    """``"bending"`` in the JSON network: the same strut as above, solved from the problem file."""
    from core.engine.problem import parse_problem, solve_problem

    n = 8
    net = _strut(n, lateral=2.0)
    spec = {"network": {
        "nodes": net.nodes.tolist(),
        "members": [{"i": int(i), "j": int(j), "kind": "strut", "rest_length": L / n, "ea": EA} for i, j in net.edges],
        "supports": [{"node": k, "fix": [bool(v) for v in net.fixed[k]]} for k in range(n + 1)],
        "loads": [{"node": n // 2, "force": [0.0, 0.0, -2.0]}],
        "bending": [{"nodes": [int(a), int(b), int(c)], "ei": EI} for a, b, c in net.hinges]},
        "solver": {"tolerance": TOL}}
    res = solve_problem(parse_problem(spec))
    assert res.status is Status.CONVERGED, res.message
    assert -res.nodes[n // 2, 2] == pytest.approx(2.0 * L**3 / (48 * EI) * (1 + 2 / n**2), rel=2e-3)
    from core.engine.problem import InputError

    bad = {**spec, "network": {**spec["network"], "bending": [{"nodes": [0, 2, 3], "ei": EI}]}}
    with pytest.raises(InputError, match=r"network.bending\[0\].nodes: nodes 0 and 2 are not joined"):
        solve_problem(parse_problem(bad))
