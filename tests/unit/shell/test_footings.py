"""Footings: a strut end in a socket, against closed-form statics; a base's lift, sliding and tipping thresholds.

- A rigid strut turning about its foot against a rotational spring k under a load P square to its first
  direction: moment equilibrium about the foot, ``k sin(theta) = P L cos(theta)``, so ``tan(theta) = P L / k``
  at any rotation (a lever on a torsion spring).
- A cantilever of n segments (the discrete elastic rod: each interior hinge of stiffness EI / l) on a socket
  of stiffness k under a tip load P: each hinge at distance x_j from the tip turns by ``P x_j l / EI``, the
  socket by ``P L / k``, so the tip deflects ``P l^3 (n - 1) n (2 n - 1) / (6 EI) + P L^2 / k``, which tends
  to the beam's ``P L^3 / (3 EI) + P L^2 / k`` (Gere and Goodno, Mechanics of Materials, table G-1, a
  cantilever on a rotational spring). Its chord then turns by ``M (1 / k + L / (3 EI))`` with M = P L:
  :meth:`Footing.rotational_stiffness`, the stiffness the shell model gives a socketed foot's strut.
- A base of mass m on a floor of friction mu: it lifts when the foot pulls up by m g, slides when the
  horizontal force reaches mu (m g + V), tips when M + H h reaches (m g + V) r.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.engine.mechanics import residual
from core.engine.network import NetworkError, build_network
from core.engine.solver import SolverOptions, solve
from core.shell.design import Design
from core.shell.materials import Footing, StrutSection
from core.shell.presets import PRESETS
from core.types import GRAVITY

EA = 1e9  # N: axially rigid at these loads
L = 1.5  # m


def _post(n: int, ei: float, k: float, load: float, ea: float = EA):
    """A strut of n segments up the z axis from a pinned foot at the origin, held in y, a socket of stiffness k
    (a hinge to an anchor below the foot) and the interior hinges of EI; a load ``load`` along +x at the tip."""
    z = np.linspace(0.0, L, n + 1)
    nodes = np.c_[np.zeros(n + 1), np.zeros(n + 1), z]
    edges = np.c_[np.arange(n), np.arange(1, n + 1)]
    fixed = np.zeros((n + 1, 3), bool)
    fixed[0] = True
    fixed[:, 1] = True
    loads = np.zeros((n + 1, 3))
    loads[n, 0] = load
    hinges = np.c_[np.arange(n - 1), np.arange(1, n), np.arange(2, n + 1)] if n > 1 else None
    net = build_network(nodes=nodes, edges=edges, is_cable=False, rest_length=np.full(n, L / n), ea=ea,
                        fixed=fixed, loads=loads, hinges=hinges, hinge_ei=None if hinges is None else ei)
    return net.with_anchored_hinges([[0.0, 0.0, -L]], [[0, 1]], [k])


def test_a_rigid_lever_on_a_socket_turns_as_its_moment_balance_says() -> None:
    k = 150.0  # N m / rad: the pavilion's feet (3 EI / L of a 14 mm tube)
    for load in (1.0, 30.0, 100.0):  # P L / k from 0.01 to 1: a large rotation too
        res = solve(_post(1, 1.0, k, load), options=SolverOptions(tolerance=1e-10))
        assert res.converged, res.message
        top = res.nodes[1]
        theta = math.atan2(top[0], top[2])
        assert math.tan(theta) == pytest.approx(load * L / k, rel=1e-7)
        # the foot and the anchor together give the structure back the load, and the anchor the couple
        r, _, _ = residual(_post(1, 1.0, k, load), res.nodes)
        reaction = -(r[0] + r[2])
        assert reaction == pytest.approx([-load, 0.0, 0.0], abs=1e-6 * load)


@pytest.mark.parametrize("n", [8, 16])
def test_a_socketed_cantilever_deflects_as_the_discrete_rod_and_the_beam_say(n: int) -> None:
    ei, k, load = 80.0, 500.0, 0.05  # a small load: the linear deflection to 1e-6
    res = solve(_post(n, ei, k, load, ea=1e5), options=SolverOptions(tolerance=1e-7))
    assert res.converged, res.message
    seg = L / n
    discrete = load * seg**3 * (n - 1) * n * (2 * n - 1) / (6 * ei) + load * L**2 / k
    assert res.nodes[n, 0] == pytest.approx(discrete, rel=1e-5)


def test_the_feet_rotational_stiffness_is_the_socket_in_series_with_the_strut() -> None:
    section = StrutSection()
    footing = Footing(kind="socket")
    ei = section.sleeve_knockdown * section.ei
    seat = footing.socket_stiffness(section)
    assert seat == pytest.approx(footing.socket_modulus * section.outer_diameter / footing.socket_wall
                                 * footing.socket_depth**3 / 12)
    # the engine's socketed cantilever, its 1/n error taken out by two meshes (Richardson), against the chord
    load = 0.05
    tips = [solve(_post(n, ei, seat, load, ea=1e5), options=SolverOptions(tolerance=1e-7)).nodes[n, 0]
            for n in (32, 64)]
    tip = 2 * tips[1] - tips[0]
    chord_stiffness = load * L / (tip / L)
    assert float(footing.rotational_stiffness(section, L)) == pytest.approx(chord_stiffness, rel=2e-3)
    assert float(Footing(kind="clamp").rotational_stiffness(section, L)) == pytest.approx(3 * ei / L)
    assert float(Footing().rotational_stiffness(section, L)) == 0.0
    # the seat's capacity: the tube's elastic moment, unless the cone's bearing is less
    assert footing.moment_capacity(section) == pytest.approx(section.elastic_moment)
    soft = Footing(kind="socket", socket_bearing_strength=1e6)
    assert soft.moment_capacity(section) == pytest.approx(1e6 * section.outer_diameter * soft.socket_depth**2 / 4)


def test_a_base_lifts_slides_and_tips_at_its_thresholds() -> None:
    footing = Footing(kind="socket", base_mass=10.0, friction=0.4, base_radius=0.15, seat_height=0.05)
    w = 10.0 * GRAVITY
    for scale, above in ((0.99, False), (1.01, True)):
        lift = footing.base_checks(np.array([[0.0, 0.0, -scale * w]]), np.zeros(1), GRAVITY)["lift"]
        assert bool(lift[0] > 1.0) is above
        v = 30.0  # N pressing down
        slide = footing.base_checks(np.array([[scale * 0.4 * (w + v), 0.0, v]]), np.zeros(1), GRAVITY)["slide"]
        assert bool(slide[0] > 1.0) is above and slide[0] == pytest.approx(scale)
        h = 20.0
        m = scale * (w + v) * 0.15 - h * 0.05
        tip = footing.base_checks(np.array([[0.0, h, v]]), np.array([m]), GRAVITY)["tip"]
        assert tip[0] == pytest.approx(scale)
    # a base that has lifted holds nothing: its sliding and tipping are past any threshold, and finite
    lifted = footing.base_checks(np.array([[1.0, 0.0, -2 * w]]), np.array([1.0]), GRAVITY)
    assert lifted["slide"][0] > 1.0 and lifted["tip"][0] > 1.0 and np.isfinite(lifted["tip"][0])
    # anchored: nothing to check
    assert all(len(v) == 0 for v in Footing().base_checks(np.zeros((1, 3)), np.zeros(1), GRAVITY).values())


def test_sockets_need_the_physical_model_on_feet_and_anchors_are_checked() -> None:
    with pytest.raises(ValueError, match="footing.kind"):
        Design(**{**PRESETS["pavilion-2019-linear"], "footing": {"kind": "socket"}})  # abstract forces
    with pytest.raises(ValueError, match="footing.kind"):
        Design(**{**PRESETS["pavilion-2019"], "feet": "none"})  # nothing to seat
    assert Design(**PRESETS["pavilion-2019"]).footing.kind == "socket"
    net = _post(1, 1.0, 1.0, 0.0)
    with pytest.raises(NetworkError, match="anchors"):
        net.with_anchored_hinges([[0.0, 0.0, -1.0]], [[0, 0]], [1.0])
    with pytest.raises(NetworkError, match="anchors"):
        net.with_anchored_hinges([[0.0, 0.0, -1.0]], [[0, 1]], [-1.0])
