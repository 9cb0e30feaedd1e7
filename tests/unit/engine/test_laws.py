"""Non-linear member laws through the engine: the knit patch test, a catenary, the law's own
consistency (force, tangent and energy) and its validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

from core.engine.laws import law_forces, law_tangents, make_laws
from core.engine.mechanics import residual
from core.engine.network import build_network
from core.engine.solver import SolverOptions, solve
from core.engine.tangent import Assembler
from core.shell.materials import j_curve
from core.shell.model import tributary_widths
from core.types import GRAVITY
from tests.support.meshes import area_shares, hencky_disc

KNIT = j_curve(200.0)


def _patch(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit square meshed n x n, Delaunay triangles; the points off the boundary's neighbours
    jittered (seeded), so that no angle facing the boundary is obtuse (a tension-only knit cannot
    stand for the negative cotangent weight such an angle would need)."""
    h = 1.0 / n
    g = np.array([(i * h, j * h) for i in range(n + 1) for j in range(n + 1)])
    inner = (g > 1.5 * h).all(axis=1) & (g < 1 - 1.5 * h).all(axis=1)
    g[inner] += np.random.default_rng(seed).uniform(-0.15 * h, 0.15 * h, (int(inner.sum()), 2))
    tri = Delaunay(g).simplices
    e = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    return g, np.unique(e, axis=0), tri


@pytest.mark.parametrize("n", [3, 7, 15])
def test_patch_test_a_stretched_knit_carries_its_tension_per_width_on_any_mesh(n: int) -> None:
    """An equibiaxially stretched patch (strain 0.8, on the J-curve's stiffening part) must carry the
    material's tension per width across its edge, and its interior nodes must be in equilibrium,
    whatever the mesh: the membrane, not the mesh, sets the stiffness."""
    xy, edges, tri = _patch(n, seed=n)
    width = tributary_widths(xy, edges, tri)
    laws = make_laws([(KNIT.strain, KNIT.tension)], np.c_[np.zeros(len(edges)), -np.ones(len(edges))],
                     np.c_[width, np.zeros(len(edges))])
    strain = 0.8
    nodes = np.c_[xy * (1 + strain), np.zeros(len(xy))]
    boundary = (xy < 1e-9).any(axis=1) | (xy > 1 - 1e-9).any(axis=1)
    fixed = np.zeros((len(xy), 3), bool)
    fixed[boundary] = True
    fixed[:, 2] = True
    rest = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1)
    net = build_network(nodes=nodes, edges=edges, is_cable=True, rest_length=rest, ea=1.0, fixed=fixed, laws=laws)
    r, _, force = residual(net, nodes)
    tension = float(KNIT.at(strain))
    assert np.abs(r[~boundary]).max() <= 1e-9 * tension
    right = xy[:, 0] > 1 - 1e-9
    assert -r[right, 0].sum() == pytest.approx(tension * 1.0, rel=1e-9)  # per metre of flat width
    top = xy[:, 1] > 1 - 1e-9
    assert -r[top, 1].sum() == pytest.approx(tension * 1.0, rel=1e-9)
    assert np.all(force >= 0)


@pytest.mark.slow
def test_a_chain_of_knit_law_links_hangs_as_the_catenary() -> None:
    """A nearly inextensible chain under its own weight against the catenary y = a cosh(x/a):
    length 2 a sinh(S / 2a), sag a (cosh(S / 2a) - 1), horizontal tension w a."""
    from scipy.optimize import brentq

    span, length, n, mass = 10.0, 12.0, 200, 0.5  # m, m, links, kg/m
    stiff = 1e7  # N per unit strain: T / EA below 1e-4
    table = ([0.0, 0.5, 1.0], [0.0, 0.5 * stiff, 1.0 * stiff])
    link = length / n
    t = np.linspace(0, 1, n + 1)
    nodes = np.c_[t * span, np.zeros(n + 1), -3.6 * np.sin(np.pi * t)]  # a start a little longer than the chain
    edges = np.c_[np.arange(n), np.arange(1, n + 1)]
    fixed = np.zeros((n + 1, 3), bool)
    fixed[[0, n]] = True
    fixed[:, 1] = True
    laws = make_laws([table], np.c_[np.zeros(n), -np.ones(n)], np.c_[np.ones(n), np.zeros(n)])
    net = build_network(nodes=nodes, edges=edges, is_cable=True, rest_length=np.full(n, link), ea=stiff,
                        fixed=fixed, member_mass=np.full(n, mass * link), laws=laws)
    res = solve(net, options=SolverOptions(tolerance=1e-8))
    assert res.converged, res.message
    a = brentq(lambda a: 2 * a * np.sinh(span / (2 * a)) - length, 0.1, 100.0)
    sag = a * (np.cosh(span / (2 * a)) - 1)
    w = mass * GRAVITY
    assert -res.nodes[:, 2].min() == pytest.approx(sag, rel=2e-3)
    assert res.forces.min() == pytest.approx(w * a, rel=2e-3)  # the horizontal tension, at the low point


def test_force_tangent_and_energy_agree_and_the_assembled_tangent_is_the_derivative() -> None:
    rng = np.random.default_rng(3)
    nodes = rng.uniform(-1, 1, (6, 3))
    edges = np.array([(i, j) for i in range(6) for j in range(i + 1, 6)])
    m = len(edges)
    rest = 0.6 * np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    course = j_curve(80.0)
    laws = make_laws([(KNIT.strain, KNIT.tension), (course.strain, course.tension)],
                     np.tile([0, 1], (m, 1)), rng.uniform(0.1, 0.5, (m, 2)))
    fixed = np.zeros((6, 3), bool)
    fixed[:3] = True
    net = build_network(nodes=nodes, edges=edges, is_cable=True, rest_length=rest, ea=1.0, fixed=fixed, laws=laws)
    length = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    h = 1e-7
    df = (law_forces(laws, length + h, rest, net.ea) - law_forces(laws, length - h, rest, net.ea)) / (2 * h)
    assert np.allclose(df * rest, law_tangents(laws, length, rest, net.ea), rtol=1e-6)
    dof = np.full(18, -1)
    dof[9:] = np.arange(9)
    asm = Assembler(net, dof)
    r0, e0, data = asm.upper(nodes)
    k = asm.full(data).toarray()
    for q in range(9):
        x = nodes.copy()
        x.reshape(-1)[9 + q] += h
        r1, e1, _ = asm.upper(x)
        x.reshape(-1)[9 + q] -= 2 * h
        r2, e2, _ = asm.upper(x)
        assert np.allclose(-(r1 - r2).reshape(-1)[9:] / (2 * h), k[:, q], rtol=1e-5, atol=1e-6 * np.abs(k).max())
        assert (e1 - e2) / (2 * h) == pytest.approx(-r0.reshape(-1)[9 + q], rel=1e-5, abs=1e-8)


@pytest.mark.parametrize(("tables", "field"), [
    ([([0.0, 1.0, 0.5], [0.0, 1.0, 2.0])], "laws[0].strain[2]"),
    ([([0.0, 1.0, 2.0], [0.0, 2.0, 1.0])], "laws[0].force[2]"),
    ([([0.1, 1.0], [0.0, 1.0])], "laws[0]: the first point"),
])
def test_bad_tables_name_the_point(tables: list, field: str) -> None:
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        make_laws(tables, [[0, -1]], [[1.0, 0.0]])


def _foppl_hencky(p: float, a: float, et: float, nu: float) -> tuple[float, float]:
    """Central deflection and central tension per width of a clamped circular membrane under a
    uniform lateral pressure, from the axisymmetric Foppl-Hencky equations (Timoshenko and
    Woinowsky-Krieger, Theory of Plates and Shells, Sec. 96) integrated by scipy: radial
    equilibrium d(r N_r)/dr = N_t, vertical N_r w' = -p r / 2, strains u' + w'^2 / 2 and u / r,
    plane-stress Hooke's law; u(a) = 0 found by shooting on the central tension."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    def rhs(r: float, y: np.ndarray) -> list[float]:
        u, n = y
        slope = -p * r / (2 * n)
        return [n * (1 - nu**2) / et - nu * u / r - 0.5 * slope**2, (et * u / r + (nu - 1) * n) / r]

    r0 = 1e-6 * a

    def shoot(n0: float) -> object:
        return solve_ivp(rhs, [r0, a], [r0 * n0 * (1 - nu) / et, n0], rtol=1e-11, atol=1e-14, dense_output=True)

    n0 = brentq(lambda n: shoot(n).y[0, -1], 1e-6 * et, et)
    r = np.linspace(r0, a, 20001)
    n = shoot(n0).sol(r)[1]
    return float(np.trapezoid(p * r / (2 * n), r)), float(n0)


@pytest.mark.slow
def test_the_membrane_reference_reproduces_hencky() -> None:
    """The reference itself: at Poisson 0.3, Hencky's w0 = 0.662 a (p a / E t)^(1/3) and central
    stress 0.423 (E p^2 a^2 / t^2)^(1/3) as printed by Timoshenko (physics notes), whose
    coefficients later corrections (Chien 1948, Fichter 1997: 0.653 and 0.431) move by 1-2 %."""
    w0, n0 = _foppl_hencky(10.0, 1.0, 1e4, 0.3)
    assert w0 == pytest.approx(0.662 * (10.0 / 1e4) ** (1 / 3), rel=0.025)
    assert n0 == pytest.approx(0.423 * (1e4 * 10.0**2) ** (1 / 3), rel=0.025)


@pytest.mark.slow
def test_a_knit_disc_under_pressure_bulges_as_the_foppl_hencky_membrane() -> None:
    """A clamped disc of knit-law bars (cotangent widths) under 10 Pa: its centre deflection and
    central tension against the continuum membrane of Poisson 1/3 and uniaxial stiffness 2/3 of the
    bars' (the bar net's equivalent membrane: equibiaxially exact, see KnitCurve), on a mesh fine
    enough to be converged (refining it changes w0 by 0.1 %)."""
    et, p = 1e4, 10.0
    xy, tri, _ = hencky_disc(12)
    edges = np.unique(np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    width = tributary_widths(xy, edges, tri)
    m = len(edges)
    laws = make_laws([([0.0, 1.0], [0.0, et])], np.c_[np.zeros(m), -np.ones(m)], np.c_[width, np.zeros(m)])
    fixed = np.zeros((len(xy), 3), bool)
    fixed[np.linalg.norm(xy, axis=1) > 1 - 1e-9] = True
    loads = np.zeros((len(xy), 3))
    loads[:, 2] = p * area_shares(xy, tri)
    rest = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1)
    net = build_network(nodes=np.c_[xy, np.zeros(len(xy))], edges=edges, is_cable=True, rest_length=rest,
                        ea=et * width + 1e-9, fixed=fixed, loads=loads, laws=laws)
    res = solve(net, options=SolverOptions(tolerance=1e-10, perturbation=(0.0, 0.0, 1e-3)))
    assert res.converged, res.message
    w0, n0 = _foppl_hencky(p, 1.0, 2.0 / 3.0 * et, 1.0 / 3.0)
    assert res.nodes[0, 2] == pytest.approx(w0, rel=0.02)
    centre = (edges == 0).any(axis=1)
    assert float(np.mean(res.forces[centre] / width[centre])) == pytest.approx(n0, rel=0.04)
