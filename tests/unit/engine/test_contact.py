"""Crossing struts that bear on each other: the engine's one-sided contact.

- Two crossing struts held apart by a stretched patch (four cables from the ends of one to the
  ends of the other, shorter than the struts hold them): the contact force balances the patch's
  out-of-plane pull on either strut, computed here from the returned geometry and Hooke's law
  alone; with the order swapped the patch warps the other way, by the same amount.
- No layout lets the struts pass through each other: over random crossings the distance of the two
  struts' polylines (a segment-to-segment distance in tests/support) is at least the gap, less the
  penalty's overlap ``F / k``.
- The gap's gradient and the compiled tangent against central differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.engine.elements.contacts import contact_forces, contact_gradient
from core.engine.mechanics import residual
from core.engine.network import NetworkError, NetworkSpec, build_network, network_from_spec
from core.engine.relax import RELAX_CONVERGED, RelaxState, relax
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import Assembler
from tests.support.references import strut_distance

GAP = 0.014  # m: two 14 mm tubes, axis to axis
EI = 130.0  # N m^2: about a 14 x 1 mm carbon tube


def _cross(side: tuple[float, float, float] = (0.0, 0.0, 1.0), *, a: float = 0.45, b: float = 0.75,
           angle: float = 90.0, prestress: float = 0.02, ei: float = EI, gap: float = GAP):
    """Strut A (nodes 0-1-2) along x, strut B (3-4-5) at ``angle`` to it, crossing at their middles
    (nodes 1 and 4), four cables from A's ends to B's ends ``prestress`` shorter than the flat
    distance; no supports (the solver holds the rigid motions)."""
    t = np.radians(angle)
    d = np.array([np.cos(t), np.sin(t), 0.0])
    nodes = [(-a, 0, 0), (0, 0, 0), (a, 0, 0), tuple(-b * d), (0, 0, 0), tuple(b * d)]
    edges = [(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (3, 2), (2, 5), (5, 0)]
    x = np.array(nodes, float)
    flat = [float(np.linalg.norm(x[j] - x[i])) for i, j in edges[4:]]
    rest = [a, a, b, b] + [f * (1 - prestress) for f in flat]
    return build_network(nodes=nodes, edges=edges, is_cable=[False] * 4 + [True] * 4, rest_length=rest,
                         ea=[4.6e6] * 4 + [2e3] * 4, hinges=[(0, 1, 2), (3, 4, 5)], hinge_ei=ei,
                         contacts=[(0, 1, 2, 3, 4, 5)], contact_gap=gap, contact_side=side)


def _cable_pull(net, x: np.ndarray, nodes: tuple[int, ...]) -> np.ndarray:
    """The cables' total pull (N) on ``nodes``, from the geometry and Hooke's law."""
    out = np.zeros(3)
    for k, (i, j) in enumerate(net.edges):
        if not net.is_cable[k]:
            continue
        d = x[j] - x[i]
        length = float(np.linalg.norm(d))
        tension = max(0.0, net.ea[k] * (length - net.rest_length[k]) / net.rest_length[k])
        if i in nodes:
            out += tension * d / length
        if j in nodes:
            out -= tension * d / length
    return out


@pytest.mark.parametrize("side", [(0.0, 0.0, 1.0), (0.0, 0.0, -1.0)])
def test_contact_force_balances_the_patch_pull(side: tuple[float, float, float]) -> None:
    net = _cross(side)
    r = solve(net, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3)))
    assert r.converged and r.stable, r.message
    x = r.nodes
    _, lam, _ = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)
    n = np.cross(x[2] - x[0], x[5] - x[3])
    n /= np.linalg.norm(n)
    pull_b = _cable_pull(net, x, (3, 4, 5))
    pull_a = _cable_pull(net, x, (0, 1, 2))
    assert lam[0] > 1.0  # N: the patch presses the struts together
    # the contact's net force on each strut is along the common normal: it balances the pull there
    assert abs(abs(pull_b @ n) - lam[0]) <= 1e-6 * lam[0]
    assert abs(abs(pull_a @ n) - lam[0]) <= 1e-6 * lam[0]
    # the first strut lies on its side of the second, the gap held to the penalty's overlap
    s = np.sign(n @ np.array(side))
    assert s * n @ (x[1] - x[4]) >= GAP * (1 - 1e-6)


def test_swapping_the_order_warps_the_patch_the_other_way() -> None:
    warps = []
    for side in ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)):
        r = solve(_cross(side), options=SolverOptions(perturbation=(0.0, 0.0, 1e-3)))
        assert r.converged, r.message
        x = r.nodes
        warps.append(0.5 * (x[0, 2] + x[2, 2]) - 0.5 * (x[3, 2] + x[5, 2]))  # A's ends over B's
    assert warps[0] > 0.5 * GAP and warps[1] < -0.5 * GAP
    assert warps[0] == pytest.approx(-warps[1], rel=1e-6)


@pytest.mark.slow
@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(a=st.floats(0.2, 1.0), b=st.floats(0.2, 1.0), angle=st.floats(35.0, 145.0), prestress=st.floats(0.005, 0.05),
       ei=st.floats(20.0, 500.0), up=st.booleans())
def test_no_layout_lets_the_struts_pass_through(a: float, b: float, angle: float, prestress: float, ei: float,
                                               up: bool) -> None:
    net = _cross((0.0, 0.0, 1.0 if up else -1.0), a=a, b=b, angle=angle, prestress=prestress, ei=ei)
    r = solve(net, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3)))
    x = r.nodes  # every returned form, converged or not (a patch too slack to press is a mechanism)
    _, lam, _ = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)
    overlap = float(lam[0] / net.contact_stiffness[0])
    distance = strut_distance(x, (0, 1, 2), (3, 4, 5))
    assert distance >= GAP - overlap - 1e-3 * GAP


def test_gap_gradient_against_central_differences() -> None:
    rng = np.random.default_rng(3)
    x = rng.normal(size=(6, 3))
    rows = np.arange(6)[None, :]
    for sign in (1.0, -1.0):
        _, grad = contact_gradient(x, rows, np.array([0.1]), np.array([sign]))
        h = 1e-6
        for node in range(6):
            for axis in range(3):
                xp, xm = x.copy(), x.copy()
                xp[node, axis] += h
                xm[node, axis] -= h
                fd = (contact_gradient(xp, rows, np.array([0.1]), np.array([sign]))[0][0]
                      - contact_gradient(xm, rows, np.array([0.1]), np.array([sign]))[0][0]) / (2 * h)
                assert abs(fd - grad[0, node, axis]) <= 1e-8


def test_tangent_of_a_pressed_contact_against_central_differences() -> None:
    net = _cross()
    x = solve(net, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3))).nodes.copy()
    x[4, 2] += 1e-4  # press deeper, off the kink at g = 0
    x[1, 0] += 2e-3  # and slide the crossing off-centre: the end nodes' terms count
    n_dof = 3 * net.n_nodes
    asm = Assembler(net, np.arange(n_dof))
    k = asm.full(asm.upper(x)[2]).toarray()
    fd = np.zeros_like(k)
    h = 1e-7
    for col in range(n_dof):
        xp, xm = x.copy().reshape(-1), x.copy().reshape(-1)
        xp[col] += h
        xm[col] -= h
        rp = residual(net, xp.reshape(-1, 3))[0].reshape(-1)
        rm = residual(net, xm.reshape(-1, 3))[0].reshape(-1)
        fd[:, col] = -(rp - rm) / (2 * h)
    assert np.abs(fd - k).max() <= 1e-7 * np.abs(k).max()


def test_contact_input_errors_name_the_field() -> None:
    with pytest.raises(NetworkError, match=r"contacts\[0\].nodes: needs six distinct nodes"):
        build_network(nodes=[(0, 0, 0), (1, 0, 0), (0, 1, 0)], edges=[(0, 1), (1, 2)], is_cable=False,
                      rest_length=1.0, ea=1.0, contacts=[(0, 1, 2, 0, 1, 2)], contact_gap=0.01)
    nodes = [(-1, 0, 0), (0, 0, 0), (1, 0, 0), (-1, 0.1, 0), (0, 0.1, 0), (1, 0.1, 0)]
    edges = [(0, 1), (1, 2), (3, 4), (4, 5)]
    with pytest.raises(NetworkError, match="parallel"):
        build_network(nodes=nodes, edges=edges, is_cable=False, rest_length=1.0, ea=1.0,
                      contacts=[(0, 1, 2, 3, 4, 5)], contact_gap=0.01)
    with pytest.raises(NetworkError, match=r"contacts\[0\].side"):
        build_network(nodes=[(-1, 0, 0), (0, 0, 0), (1, 0, 0), (0, -1, 0), (0, 0, 0), (0, 1, 0)], edges=edges,
                      is_cable=False, rest_length=1.0, ea=1.0, contacts=[(0, 1, 2, 3, 4, 5)], contact_gap=0.01,
                      contact_side=(1.0, 0.0, 0.0))
    with pytest.raises(NetworkError, match=r"contacts\[0\].gap"):
        build_network(nodes=[(-1, 0, 0), (0, 0, 0), (1, 0, 0), (0, -1, 0), (0, 0, 0), (0, 1, 0)], edges=edges,
                      is_cable=False, rest_length=1.0, ea=1.0, contacts=[(0, 1, 2, 3, 4, 5)], contact_gap=-0.01)


def test_contacts_from_json_match_the_arrays() -> None:
    net = _cross()
    spec = NetworkSpec.model_validate({
        "nodes": net.nodes.tolist(),
        "members": [{"i": int(i), "j": int(j), "kind": "cable" if c else "strut", "rest_length": float(r),
                     "ea": float(e)}
                    for (i, j), c, r, e in zip(net.edges, net.is_cable, net.rest_length, net.ea, strict=True)],
        "bending": [{"nodes": [0, 1, 2], "ei": EI}, {"nodes": [3, 4, 5], "ei": EI}],
        "contacts": [{"first": [0, 1, 2], "second": [3, 4, 5], "gap": GAP}],
    })
    parsed = network_from_spec(spec)
    np.testing.assert_array_equal(parsed.contacts, net.contacts)
    np.testing.assert_allclose(parsed.contact_stiffness, net.contact_stiffness)
    assert parsed.contact_sign[0] == net.contact_sign[0]
    a = solve(parsed, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3)))
    b = solve(net, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3)))
    np.testing.assert_array_equal(a.nodes, b.nodes)


def test_relaxation_holds_a_crossing_that_rests_on_the_floor() -> None:
    """Strut A lies on the floor; strut B crosses over it, its ends pinned at the height of the gap, a
    load P pressing its crossing node down. The relaxation alone must bring this to rest: the floor
    holds A, the contact holds B, and B's crossing node sits on A's at exactly the gap with nothing
    left over. Before the floor's hold was taken into the contact's reaction the two shared it and
    took turns, and the relaxation never finished (the 1:20 study on a table stalled at 1e-2)."""
    p = 3.0  # N
    nodes = [(-0.45, 0, 0), (0, 0, 0), (0.45, 0, 0), (0, -0.75, GAP), (0, 0, GAP + 0.002), (0, 0.75, GAP)]
    fixed = np.zeros((6, 3), bool)
    fixed[[0, 2], :2] = True  # A's ends slide up and down only: the floor alone holds them vertically
    fixed[[3, 5]] = True
    loads = np.zeros((6, 3))
    loads[4, 2] = -p
    net = build_network(nodes=nodes, edges=[(0, 1), (1, 2), (3, 4), (4, 5)], is_cable=False,
                        rest_length=[0.45, 0.45, 0.75, 0.75], ea=4.6e6, fixed=fixed, loads=loads, ground=True,
                        hinges=[(0, 1, 2), (3, 4, 5)], hinge_ei=EI, contacts=[(0, 1, 2, 3, 4, 5)],
                        contact_gap=GAP, contact_side=(0.0, 0.0, -1.0))
    state = RelaxState(net.nodes)
    steps, code, res, scale = relax(net, state, tol_rel=1e-9, max_iter=200_000, limit=10.0)
    assert code == RELAX_CONVERGED, f"relaxation ended with code {code}: residual {res / scale:.1e} after {steps} steps"
    x = state.x
    assert np.allclose(x[:3, 2], 0.0, atol=1e-12)  # A on the floor
    gap = contact_gradient(x, net.contacts, net.contact_gap, net.contact_sign)[0]
    assert abs(float(gap[0])) <= 1e-6 * GAP  # B on A, at the gap
    # B's crossing node: P down, B's two halves (straight to within the hinge's bending) and the contact
    # up; B is pinned level with the crossing, so its members take almost none of P: the floor takes it
    assert x[4, 2] == pytest.approx(GAP, abs=1e-6)


def test_a_stuck_contact_is_consistent_its_forces_and_tangent_against_central_differences() -> None:
    """A held contact with a tangential spring (friction that sticks), its nodes slid 4 mm apart across the
    normal and pressed: the compiled residual against the vectorized twin, the forces against central differences
    of the energy, and the tangent against central differences of the forces."""
    from core.engine.tangent import energy_state

    net = _cross().with_held_contacts(np.ones(1, bool)).with_contact_stick(5e4)
    x = solve(_cross(), options=SolverOptions(perturbation=(0.0, 0.0, 1e-3))).nodes.copy()
    x[4, 2] += 1e-4
    x[1, 0] += 3e-3
    x[4, 1] -= 2.5e-3
    r_compiled, energy = energy_state(net, x)[2:]
    r_twin = residual(net, x)[0]
    assert np.abs(r_compiled - r_twin).max() <= 1e-9 * np.abs(r_twin).max()
    h = 1e-7
    flat = x.reshape(-1)
    fd = np.zeros(flat.size)
    for k in range(flat.size):
        xp, xm = flat.copy(), flat.copy()
        xp[k] += h
        xm[k] -= h
        fd[k] = -(energy_state(net, xp.reshape(-1, 3))[3] - energy_state(net, xm.reshape(-1, 3))[3]) / (2 * h)
    external = net.loads.reshape(-1)
    assert np.abs(fd + external - r_twin.reshape(-1)).max() <= 1e-5 * np.abs(r_twin).max()
    n_dof = 3 * net.n_nodes
    asm = Assembler(net, np.arange(n_dof))
    k_mat = asm.full(asm.upper(x)[2]).toarray()
    fdk = np.zeros_like(k_mat)
    for col in range(n_dof):
        xp, xm = flat.copy(), flat.copy()
        xp[col] += h
        xm[col] -= h
        rp, rm = residual(net, xp.reshape(-1, 3))[0], residual(net, xm.reshape(-1, 3))[0]
        fdk[:, col] = -(rp - rm).reshape(-1) / (2 * h)
    assert np.abs(fdk - k_mat).max() <= 1e-6 * np.abs(k_mat).max()
    # the tangential force is the spring's k_t times the offset across the normal
    from core.engine.elements.contacts import bundle, stick_forces

    _, tangential = stick_forces(x, bundle(net))
    _, grad = contact_gradient(x, net.contacts, net.contact_gap, net.contact_sign)
    delta = x[1] - x[4]
    n = grad[0, 1]
    assert tangential[0] == pytest.approx(5e4 * np.linalg.norm(delta - (delta @ n) * n), rel=1e-12)
