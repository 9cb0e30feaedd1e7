"""Struts that bear on each other through the engine's contact, against hand statics and beam theory
(issue 32's verification):

- **A lever pressing on a beam-column.** Strut A, pinned at one end and on a roller at the other, is compressed
  by P; strut B crosses above A's mid-span, pinned at one end, and is loaded by W at its far end. B is a lever:
  moments about its pin give the force it presses on A with, ``F = W c_1 / c`` (the load's and the crossing's
  lever arms, from the returned geometry), about 2 W here. Under P and that F at mid-span, A deflects as
  the beam-column ``F L^3 / (48 EI) * 3 (tan u - u) / u^3`` with ``u = (L / 2) sqrt(P / EI)`` (Timoshenko &
  Gere 1961, Theory of Elastic Stability, sec. 1.3, eq. 1-13). The force reaches A through the contact alone.
- **A reciprocal triple.** Three struts in a fan, each pinned at its outer end and resting its inner end on the
  next strut at the share ``t`` of that strut's length from its pin, each loaded by W at its inner end: the
  moments of one strut about its pin, ``W l - F l + F t l = 0``, give every contact force ``F = W / (1 - t)``
  (the reciprocal frame's statics: Larsen 2008, Reciprocal Frame Architecture, ch. 3). The struts lie nearly
  flat (a 1 mm gap over 1 m), so the hand solution's vertical forces hold to 1e-4.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from core.engine.elements.contacts import contact_forces, contact_gaps
from core.engine.elements.hinges import hinge_moments
from core.engine.network import build_network
from core.engine.solver import SolverOptions, Status, solve

EI = 90.0  # N m^2: a 14 x 1 mm carbon tube
EA = 4.6e6  # N: its axial stiffness
GAP = 0.014  # m: two 14 mm tubes, axis to axis
TOL = 1e-7
"""Relative residual, as in test_bending.py: 1e-6 N of imbalance at these loads."""


def _lever_on_beam_column(n: int, axial: float, weight: float, length: float = 1.2, arm: float = 0.3,
                          lift: float = 0.0):
    """Strut A (nodes 0..n) along x on z = 0, pinned at 0, on a roller at n (z held), compressed by ``axial``
    at n, y held everywhere. Strut B along y at A's mid-span, ``GAP`` above it: its pin b0 at y = -arm, its
    crossing node b at y = 0, its far end b1 at y = +arm loaded by ``weight`` downwards (b1's x held, so B
    cannot swing in plan). One contact keeps A below B."""
    s = np.linspace(0.0, length, n + 1)
    a_nodes = np.c_[s, np.zeros(n + 1), np.zeros(n + 1)]
    mid = length / 2
    b_nodes = np.array([[mid, -arm, GAP + lift], [mid, 0.0, GAP + lift], [mid, arm, GAP + lift]])
    nodes = np.r_[a_nodes, b_nodes]
    b0, b, b1 = n + 1, n + 2, n + 3
    edges = np.r_[np.c_[np.arange(n), np.arange(1, n + 1)], [[b0, b], [b, b1]]]
    rest = np.r_[np.full(n, length / n), [arm, arm]]
    fixed = np.zeros((n + 4, 3), bool)
    fixed[:n + 1, 1] = True
    fixed[0] = True
    fixed[n, 2] = True
    fixed[b0] = True
    fixed[b1, 0] = True
    loads = np.zeros((n + 4, 3))
    loads[n, 0] = -axial
    loads[b1, 2] = -weight
    hinges = np.r_[np.c_[np.arange(n - 1), np.arange(1, n), np.arange(2, n + 1)], [[b0, b, b1]]]
    k = n // 2
    return build_network(nodes=nodes, edges=edges, is_cable=False, rest_length=rest, ea=EA, fixed=fixed,
                         loads=loads, hinges=hinges, hinge_ei=EI,
                         contacts=[(k - 1, k, k + 1, b0, b, b1)], contact_gap=GAP, contact_side=[0.0, 0.0, -1.0])


@pytest.mark.parametrize(("ratio", "sets", "lift"), [(0.0, 0, 0.0), (0.3, 0, 0.0), (0.6, 0, 0.0), (0.3, 6, 0.0),
                                                     (0.6, 6, 0.002)])
def test_a_lever_pressing_through_the_contact_deflects_a_beam_column(ratio: float, sets: int, lift: float) -> None:
    """With the one-sided penalty (``sets`` 0) and with the active set: from touching, the contact held from the
    start; from 2 mm apart, B falls onto A under the one-sided penalty first and is then held."""
    n, length, weight = 32, 1.2, 0.5
    pcr = np.pi**2 * EI / length**2
    axial = ratio * pcr
    net = _lever_on_beam_column(n, axial, weight, lift=lift)
    res = solve(net, options=SolverOptions(tolerance=TOL, contact_sets=sets))
    assert res.status is Status.CONVERGED, res.message
    if sets:
        assert res.extra["contacts_closed"] == 1 and res.extra["contact_sets"] == (1 if lift == 0 else 2)
    x = res.nodes
    b0, b, b1 = n + 1, n + 2, n + 3
    _, lam, _ = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)
    force = float(lam[0])
    # the lever's statics from the returned geometry: the load's moment about B's pin is the contact's
    lever = weight * (x[b1, 1] - x[b0, 1]) / (x[b, 1] - x[b0, 1])
    assert force == pytest.approx(lever, rel=2e-3)
    assert force == pytest.approx(2 * weight, rel=0.02)  # the lever's ratio, 2, in the undeformed geometry
    # the struts touch: the gap closes to the penalty's overlap F / k, a hundredth of A's deflection or less
    gap = float(contact_gaps(x, net.contacts, net.contact_gap, net.contact_sign)[0])
    deflection = -x[n // 2, 2]
    assert -gap == pytest.approx(force / net.contact_stiffness[0], rel=1e-6) and -gap < 0.01 * deflection
    u = 0.5 * length * np.sqrt(axial / EI)
    amplification = 1.0 if ratio == 0 else 3 * (np.tan(u) - u) / u**3
    exact = force * length**3 / (48 * EI) * amplification
    assert deflection == pytest.approx(exact * (1 + 2 / n**2), rel=5e-3)  # the discrete rod's own value
    assert deflection == pytest.approx(exact, rel=6e-3)
    # A's mid-span moment, the beam-column's M = F L / 4 amplified by tan(u) / u (sec. 1.3, eq. 1-12)
    m_amp = 1.0 if ratio == 0 else np.tan(u) / u
    moments = hinge_moments(x, net.hinges, net.hinge_stiffness)
    assert moments[n // 2 - 1] == pytest.approx(force * length / 4 * m_amp, rel=0.01)


def _triple(t: float, weight: float, gap: float = 0.001, radius: float = 1.0, tip: float = 0.1, segments: int = 1,
            ei: float = EI * 1e3, stiffness: float | None = None):
    """Three struts at 120 degrees: strut i from its pin O_i on a circle of ``radius`` through its crossing node
    C_i (at the share ``t`` of the way to E_i) to its bearing node E_i, which rests on C_(i+1) ``gap`` above it,
    and on to a tip T_i ``tip`` m past it (a reciprocal strut reaches past its neighbour). Each strut is
    O_i - C_i - E_i - T_i, O_i - C_i and C_i - E_i in ``segments`` equal pieces each, hinged at every interior
    node; W down at each E_i. Each tip is on a roller across its strut in plan: the frictionless contacts would
    let the struts swing in plan (a mechanism); the rollers carry only the contacts' small horizontal components.
    Returns the network, each strut's chain of nodes and each strut's unit direction."""
    angles = np.radians([90.0, 210.0, 330.0])
    pins = np.c_[radius * np.cos(angles), radius * np.sin(angles), np.zeros(3)]
    # E_i lies over C_(i+1) = O_(i+1) + t (E_(i+1) - O_(i+1)): a linear system for the three plan positions
    a = np.eye(3)
    rhs = np.zeros((3, 2))
    for i in range(3):
        j = (i + 1) % 3
        a[i, j] -= t
        rhs[i] = (1 - t) * pins[j, :2]
    plan = np.linalg.solve(a, rhs)
    # heights, alike by symmetry: z(E) = z(C_next) + gap with z(C) = t z(E), so z(E) = gap / (1 - t)
    ends = np.c_[plan, np.full(3, gap / (1 - t))]
    direction = (ends - pins) / np.linalg.norm(ends - pins, axis=1)[:, None]
    share = np.r_[np.linspace(0.0, t, segments + 1)[:-1], np.linspace(t, 1.0, segments + 1)]
    m = len(share) + 1  # nodes per strut: O .. C .. E, then T
    nodes = np.concatenate([np.r_[pins[i] + share[:, None] * (ends[i] - pins[i]), [ends[i] + tip * direction[i]]]
                            for i in range(3)])
    chains = [list(range(i * m, (i + 1) * m)) for i in range(3)]
    edges = [(p, q) for c in chains for p, q in zip(c, c[1:], strict=False)]
    rest = [float(np.linalg.norm(nodes[q] - nodes[p])) for p, q in edges]
    hinges = [c[k:k + 3] for c in chains for k in range(m - 2)]
    cross, bear = [c[segments] for c in chains], [c[2 * segments] for c in chains]
    contacts = [(bear[i] - 1, bear[i], bear[i] + 1, cross[j] - 1, cross[j], cross[j] + 1)
                for i, j in ((0, 1), (1, 2), (2, 0))]  # strut i's E_i on strut j's C_j
    fixed = np.zeros((3 * m, 3), bool)
    for i, c in enumerate(chains):  # each tip on a roller across its strut in plan (the axis nearest the plan
        fixed[c[0]] = True  # normal): the struts may not swing in plan (no friction here)
        perp = np.array([-direction[i, 1], direction[i, 0]])
        fixed[c[-1], int(np.argmax(np.abs(perp)))] = True
    loads = np.zeros((3 * m, 3))
    loads[bear, 2] = -weight
    net = build_network(nodes=nodes, edges=edges, is_cable=False, rest_length=rest, ea=EA, fixed=fixed,
                        loads=loads, hinges=hinges, hinge_ei=ei, contacts=contacts, contact_gap=gap,
                        contact_side=[0.0, 0.0, 1.0], contact_stiffness=stiffness)
    return net, chains, direction


@pytest.mark.parametrize(("t", "sets"), [(0.3, 0), (0.5, 0), (0.5, 6)])
def test_a_reciprocal_triple_carries_w_over_one_minus_t_at_each_contact(t: float, sets: int) -> None:
    weight = 10.0
    net, chains, _ = _triple(t, weight)
    res = solve(net, options=SolverOptions(tolerance=TOL, contact_sets=sets))
    assert res.status is Status.CONVERGED, res.message
    _, lam, _ = contact_forces(res.nodes, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)
    assert lam == pytest.approx(np.full(3, weight / (1 - t)), rel=1e-4)
    # each strut bends at its crossing under the moment the hand statics give: at C_i, the bearing's
    # F (1 - t) l less the load's W (1 - t) l from the strut's end side: (F - W)(1 - t) l = t W l
    length = float(np.linalg.norm(net.nodes[chains[0][2]] - net.nodes[chains[0][0]]))
    moments = hinge_moments(res.nodes, net.hinges, net.hinge_stiffness)
    assert moments[0::2] == pytest.approx(np.full(3, t * weight * length), rel=2e-3)


def test_a_reciprocal_triple_of_bending_struts_moves_as_opensees_beam_columns_on_joints() -> None:
    """The triple with real tubes (EI 90 N m^2) that bend under W, each contact held closed as a joint: the engine's
    discrete rods against OpenSees' corotational elastic beam-columns (cubic, with rotations), the joints a
    spring of the same stiffness along the struts' common normal in both. The two are different discretizations
    of one beam: their difference must fall as the discrete rod's O(1 / n^2) (a quarter per halving of the
    segments), to 0.2 % of the deflection at 16 segments, and both carry the hand statics' W / (1 - t) at every
    joint. (Measured: 12.2, 3.06, 0.77, 0.20 % at 2, 4, 8, 16 segments; 32 segments would show a floor of 0.04 %
    in plan, where the engine's normal turns with the struts and OpenSees' spring keeps its start's.)
    The standing pavilion itself cannot be put into OpenSees this way: its struts stand bent and compressed, and
    an OpenSees beam-column starts unstressed, so the state that the form-finding reached cannot be handed over;
    its self-weight case is compared on the bar net instead (tests/unit/shell/test_structure.py)."""
    from tests.support.opensees import frame_opensees

    t, weight, stiffness = 0.5, 2.0, 2e5  # a penalty of 2e5 N/m: a 20 micron overlap, 0.5 % of the deflection
    errors = []
    for segments in (2, 4, 8, 16):
        net, chains, direction = _triple(t, weight, segments=segments, ei=EI, stiffness=stiffness)
        held = np.ones(3, bool)
        res = solve(net.with_held_contacts(held), options=SolverOptions(tolerance=TOL))
        assert res.status is Status.CONVERGED, res.message
        _, lam, _ = contact_forces(res.nodes, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness,
                                   held)
        joints = []
        for a0, a, a1, b0, b, b1 in net.contacts:
            normal = np.cross(net.nodes[a1] - net.nodes[a0], net.nodes[b1] - net.nodes[b0])
            joints.append((a, b, stiffness, normal / np.linalg.norm(normal) * np.sign(normal[2])))
        edges = [tuple(e) for e in net.edges]
        x, compression = frame_opensees(net.nodes, edges, EA, EI, net.fixed, net.loads, joints,
                                        [(c[0], direction[i]) for i, c in enumerate(chains)])
        ours, peer = res.nodes - net.nodes, x - net.nodes
        assert lam == pytest.approx(np.full(3, weight / (1 - t)), rel=1e-5)
        assert compression == pytest.approx(np.full(3, weight / (1 - t)), rel=1e-5)
        errors.append(float(np.abs(ours - peer).max() / np.abs(peer).max()))
    assert all(a / b > 3.5 for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 2e-3, errors


def test_the_active_set_releases_a_contact_that_would_pull() -> None:
    """A beam-column pulled away from a strut that touched it: B is now a beam on two supports (its far end on a
    roller), unloaded, and A under a load Q down at mid-span. Held closed, the contact would pull B down with A;
    the active set sees its force pull, releases it and solves again: B stays straight, the gap opens by A's
    deflection ``Q L^3 / (48 EI) * 3 (tan u - u) / u^3`` (the same beam-column closed form), and no force acts."""
    n, length, q = 32, 1.2, 2.0
    axial = 0.3 * np.pi**2 * EI / length**2
    net = _lever_on_beam_column(n, axial, 0.0)
    b1 = n + 3
    fixed = net.fixed.copy()
    fixed[b1, 2] = True
    loads = net.loads.copy()
    loads[n // 2, 2] = -q
    net = replace(net, fixed=fixed, loads=loads)
    held = solve(net.with_held_contacts(np.ones(1, bool)), options=SolverOptions(tolerance=TOL))
    assert held.converged and contact_forces(held.nodes, net.contacts, net.contact_gap, net.contact_sign,
                                             net.contact_stiffness, np.ones(1, bool))[1][0] < -0.1 * q
    res = solve(net, options=SolverOptions(tolerance=TOL, contact_sets=6))
    assert res.status is Status.CONVERGED, res.message
    assert res.extra == {**res.extra, "contact_sets": 2, "contacts_closed": 0}
    x = res.nodes
    u = 0.5 * length * np.sqrt(axial / EI)
    exact = q * length**3 / (48 * EI) * 3 * (np.tan(u) - u) / u**3
    assert -x[n // 2, 2] == pytest.approx(exact, rel=6e-3)
    gap = float(contact_gaps(x, net.contacts, net.contact_gap, net.contact_sign)[0])
    assert gap == pytest.approx(exact, rel=6e-3)
    assert np.abs(x[n + 1:, 2] - GAP).max() < 1e-9  # B straight where it was


def test_a_stuck_crossing_carries_a_push_along_the_lower_strut_into_its_pin() -> None:
    """Friction that sticks (the knit sandwiched between the tubes): B lies on A at its mid-span, pressed by W at
    its far end as in the lever, and is pushed along A's axis by P at its crossing node, its pin on a roller along
    A (its far end held along A). Frictionless, B turns freely in plan about its far end (the push works along a
    free motion: no equilibrium). Stuck with a tangential spring k_t, the push goes through the contact into A and
    A's pin carries it (B's far end, held along A's axis, none of it), the nodes' offset across the normal is
    P / k_t, and the lever's normal force is unchanged (to the tilt stiffness ``k_t d^2`` the spring adds between
    the two struts, 0.4 N m/rad here: 0.2 % of the lever's force; with k_t = 2e5 N/m it is 17 %, which is why the
    shell's k_t is small, see core.shell.model.STICK_TILT)."""
    n, weight, push, kt = 32, 0.5, 0.02, 2e3
    net = _lever_on_beam_column(n, 0.0, weight)
    b0, b, b1 = n + 1, n + 2, n + 3
    fixed = net.fixed.copy()
    fixed[b0, 0] = False  # B's pin now a roller along A
    fixed[:n + 1, 0] = False
    fixed[0, 0] = True  # A pinned at 0, its other nodes free along x (the roller at n)
    loads = net.loads.copy()
    loads[b, 0] = push
    net = replace(net, fixed=fixed, loads=loads)
    free = solve(net, options=SolverOptions(tolerance=TOL, contact_sets=4, max_iterations=20_000))
    assert not free.converged
    stuck = net.with_contact_stick(kt)
    res = solve(stuck, options=SolverOptions(tolerance=TOL, contact_sets=4))
    assert res.status is Status.CONVERGED, res.message
    x = res.nodes
    _, lam, _ = contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness)
    lever = weight * (x[b1, 1] - x[b0, 1]) / (x[b, 1] - x[b0, 1])
    assert lam[0] == pytest.approx(lever, rel=5e-3)
    # the fixed dofs' residuals are the supports' reactions: A's pin takes the push, B's far end (held along x)
    # nothing of it: it went through the contact
    from core.engine.mechanics import residual

    r = residual(stuck, x)[0]
    assert -r[0, 0] == pytest.approx(-push, rel=1e-3)
    assert abs(r[b1, 0]) < 1e-3 * push
    k = n // 2
    delta = x[b] - x[k]
    assert abs(delta[0]) == pytest.approx(push / kt, rel=2e-3)
