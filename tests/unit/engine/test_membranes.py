"""Membrane triangles of tension-only fibre families (core.engine.elements.membranes), against closed forms
and an independent finite-element program.

- Patch tests on distorted meshes: a uniform equibiaxial stretch gives every edge the tension of the
  law (the table, interpolated here with numpy), a pure shear the diagonal family's; interior nodes stay
  on the uniform map.
- OpenSees: four equal linear families at 0, 45, 90 and 135 degrees are an isotropic plane-stress sheet
  of ``E t = 4 k / 3`` and Poisson's ratio 1/3 at small strain (a central-force lattice of 45-degree
  spacing: ``C_1111 = 3k/2, C_1122 = C_1212 = k/2``); a distorted patch prestretched and loaded at a
  point moves as OpenSees' ``tri31`` plane-stress constant-strain triangles do, to 1e-6.
- Hencky's clamped disc under pressure (Foppl-Hencky equations integrated by scipy, the reference of
  test_laws.py), with triangles, within 2 %.
- Tension field: a pure shear carries its load as a uniaxial tension at 45 degrees with ``sigma_1 = 2 tau``
  and ``sigma_2 = 0`` (Wagner's tension field, Mansfield 1989, "The bending and stretching of plates",
  ch. 9), and no deformation makes a compressive stress.
- The forces against central differences of the energy, the compiled twin against the numpy one, the
  tangent against central differences of the forces, the relaxation's bound against the Gershgorin rows.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import Delaunay

from core.engine.elements import membranes
from core.engine.laws import make_fibre_laws
from core.engine.mechanics import residual
from core.engine.network import NetworkError, build_network
from core.engine.solver import SolverOptions, polish, solve
from core.engine.tangent import Assembler, energy_state
from tests.support.meshes import area_shares, fd_tangent, hencky_disc

DIAGONALS = np.array([[1.0, 0.0], [0.0, 1.0], [math.sqrt(0.5), math.sqrt(0.5)], [math.sqrt(0.5), -math.sqrt(0.5)]])
WALE = ([0.0, 0.2, 1.0, 3.0], [0.0, 20.0, 200.0, 4000.0])  # N/m: a J-curve of three segments
COURSE = ([0.0, 0.5, 2.0], [0.0, 25.0, 500.0])
SHEAR = ([0.0, 1.0], [0.0, 40.0])


def _patch(rng: np.random.Generator, n: int = 6, jitter: float = 0.3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A unit square meshed on a jittered grid: (flat nodes, triangles, boundary mask)."""
    g = np.linspace(0.0, 1.0, n)
    xy = np.array([(x, y) for y in g for x in g])
    edge = (np.isclose(xy, 0.0) | np.isclose(xy, 1.0)).any(axis=1)
    xy[~edge] += jitter / (n - 1) * rng.uniform(-1, 1, (int((~edge).sum()), 2))
    tri = Delaunay(xy).simplices
    return xy, tri, edge


def _net(xy: np.ndarray, tri: np.ndarray, x: np.ndarray, fixed: np.ndarray, tables: list, families: np.ndarray,
         table: np.ndarray, onset: float = 0.0, loads: np.ndarray | None = None):  # type: ignore[no-untyped-def]
    t = len(tri)
    return build_network(nodes=x, edges=np.zeros((0, 2)), is_cable=[], rest_length=[], ea=[], fixed=fixed,
                         loads=loads, membranes=tri, membrane_rest=xy[tri],
                         membrane_directions=np.broadcast_to(families, (t, *families.shape)),
                         membrane_laws=make_fibre_laws(tables, onset), membrane_table=np.tile(table, (t, 1)),
                         membrane_weight=np.ones((t, len(table))))


def _edge_forces(net, x, edge, side):  # type: ignore[no-untyped-def]
    """The total reaction (N) the nodes of one side of the square need."""
    r, _, _ = residual(net, x)
    return -r[side].sum(axis=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_uniform_biaxial_stretch_gives_each_side_the_tension_of_its_law(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xy, tri, edge = _patch(rng)
    ex, ey = 0.6, 1.3
    flat = np.c_[xy, np.zeros(len(xy))]
    target = flat * np.array([1 + ex, 1 + ey, 1.0])
    start = target.copy()
    start[~edge, :2] += 0.02 * rng.standard_normal((int((~edge).sum()), 2))  # interior nodes off the map
    fixed = np.zeros((len(xy), 3), bool)
    fixed[edge] = True
    fixed[:, 2] = True
    net = _net(xy, tri, start, fixed, [WALE, COURSE], DIAGONALS[:2], np.array([0, 1]))
    res = solve(net, options=SolverOptions(tolerance=1e-12, compute_stability=False))
    assert res.converged, res.message
    np.testing.assert_allclose(res.nodes, target, atol=1e-9)
    right = edge & np.isclose(xy[:, 0], 1.0) & ~np.isclose(xy[:, 1], 0.0) & ~np.isclose(xy[:, 1], 1.0)
    top = edge & np.isclose(xy[:, 1], 1.0) & ~np.isclose(xy[:, 0], 0.0) & ~np.isclose(xy[:, 0], 1.0)
    n = int(round(math.sqrt(len(xy))))
    # the side nodes but the corners carry the side's rest length less one half segment at each end
    width = 1.0 - 1.0 / (n - 1)
    tw = float(np.interp(ex, *WALE))
    tc = float(np.interp(ey, *COURSE))
    f_right = _edge_forces(net, res.nodes, edge, right)
    f_top = _edge_forces(net, res.nodes, edge, top)
    assert f_right[0] == pytest.approx(tw * width, rel=1e-9)
    assert f_top[1] == pytest.approx(tc * width, rel=1e-9)
    assert abs(f_right[1]) < 1e-9 * tw and abs(f_top[0]) < 1e-9 * tc


@pytest.mark.parametrize("seed", [3, 4])
def test_a_pure_shear_is_carried_by_the_stretched_diagonal_alone(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xy, tri, edge = _patch(rng)
    gamma = 0.3
    f = np.array([[1.0, gamma / 2], [gamma / 2, 1.0]])
    target = np.c_[xy @ f.T, np.zeros(len(xy))]
    fixed = np.zeros((len(xy), 3), bool)
    fixed[edge] = True
    fixed[:, 2] = True
    start = target.copy()
    start[~edge, :2] += 0.01 * rng.standard_normal((int((~edge).sum()), 2))
    net = _net(xy, tri, start, fixed, [SHEAR], DIAGONALS[2:], np.array([0, 0]))
    res = solve(net, options=SolverOptions(tolerance=1e-12, compute_stability=False))
    assert res.converged, res.message
    np.testing.assert_allclose(res.nodes, target, atol=1e-9)
    data = membranes.bundle(net)
    sig, direction, fam = membranes.stresses(res.nodes, data)
    # the +45 family stretches by exactly gamma / 2, the -45 one shortens and is slack
    np.testing.assert_allclose(fam[:, 0], np.interp(gamma / 2, *SHEAR), rtol=1e-12)
    np.testing.assert_allclose(fam[:, 1], 0.0, atol=0.0)
    assert np.all(sig[:, 1] >= -1e-12) and np.allclose(sig[:, 1], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(direction[:, :2] @ DIAGONALS[2]), 1.0, atol=1e-12)


def _isotropic_sheet(xy: np.ndarray, tri: np.ndarray, x: np.ndarray, fixed: np.ndarray, k: float,
                     loads: np.ndarray | None = None):  # type: ignore[no-untyped-def]
    return _net(xy, tri, x, fixed, [([0.0, 1.0], [0.0, k])], DIAGONALS, np.zeros(4, np.int64), 0.0, loads)


def test_a_prestretched_patch_moves_as_opensees_tri31_plane_stress_triangles() -> None:
    import openseespy.opensees as ops

    rng = np.random.default_rng(7)
    xy, tri, edge = _patch(rng, n=7)
    k, eps0 = 600.0, 1e-6  # small enough for linear elasticity, large enough for round-off in |F a| - 1
    et, nu = 4.0 * k / 3.0, 1.0 / 3.0
    load_node = int(np.argmin(np.linalg.norm(xy - [0.45, 0.55], axis=1)))
    force = np.array([0.4, -0.3]) * et * eps0 * 0.05  # every fibre stays taut (checked below)
    # knitshell: boundary nodes on the stretched square, interior free, z held
    x0 = np.c_[xy * (1 + eps0), np.zeros(len(xy))]
    fixed = np.zeros((len(xy), 3), bool)
    fixed[edge] = True
    fixed[:, 2] = True
    loads = np.zeros((len(xy), 3))
    loads[load_node, :2] = force
    net = _isotropic_sheet(xy, tri, x0, fixed, k, loads)
    res = polish(net, options=SolverOptions(tolerance=3e-9, compute_stability=False))
    assert res.converged, res.message
    mine = res.nodes[:, :2] - xy
    assert membranes.fibre_strains(res.nodes, membranes.bundle(net)).min() > 0.0  # linear elasticity holds
    # OpenSees: the same mesh, linear plane stress, the boundary moved by eps0 X
    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 2)
    for n, p in enumerate(xy):
        ops.node(n + 1, *map(float, p))
    ops.nDMaterial("ElasticIsotropic", 1, et, nu)
    for e, (a, b, c) in enumerate(tri):
        area = (xy[b, 0] - xy[a, 0]) * (xy[c, 1] - xy[a, 1]) - (xy[b, 1] - xy[a, 1]) * (xy[c, 0] - xy[a, 0])
        a, b, c = (a, b, c) if area > 0 else (a, c, b)
        ops.element("tri31", e + 1, int(a) + 1, int(b) + 1, int(c) + 1, 1.0, "PlaneStress", 1)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    for n in np.flatnonzero(edge):
        ops.sp(int(n) + 1, 1, float(eps0 * xy[n, 0]))
        ops.sp(int(n) + 1, 2, float(eps0 * xy[n, 1]))
    ops.load(load_node + 1, *map(float, force))
    ops.constraints("Transformation")
    ops.numberer("RCM")
    ops.system("FullGeneral")
    ops.test("NormDispIncr", 1e-16, 10)
    ops.algorithm("Linear")
    ops.integrator("LoadControl", 1.0)
    ops.analysis("Static")
    assert ops.analyze(1) == 0
    theirs = np.array([ops.nodeDisp(n + 1) for n in range(len(xy))])
    ops.wipe()
    np.testing.assert_allclose(mine, theirs, atol=1e-6 * np.abs(theirs).max())
    moved, expected = mine - eps0 * xy, theirs - eps0 * xy  # the point load's own displacement field
    np.testing.assert_allclose(moved, expected, atol=1e-4 * np.abs(expected).max())


def _foppl_hencky(p: float, a: float, et: float, nu: float) -> tuple[float, float]:
    from tests.unit.engine.test_laws import _foppl_hencky as reference

    return reference(p, a, et, nu)


@pytest.mark.slow
def test_a_clamped_disc_of_triangles_bulges_as_hencky_s_membrane() -> None:
    k, p = 7500.0, 10.0
    xy, tri, rim = hencky_disc(12)
    fixed = np.zeros((len(xy), 3), bool)
    fixed[rim] = True
    share = area_shares(xy, tri)
    loads = np.zeros((len(xy), 3))
    loads[:, 2] = p * share
    net = _isotropic_sheet(xy, tri, np.c_[xy, np.zeros(len(xy))], fixed, k, loads)
    res = solve(net, options=SolverOptions(tolerance=1e-10, perturbation=(0.0, 0.0, 1e-3)))
    assert res.converged, res.message
    w0, n0 = _foppl_hencky(p, 1.0, 4.0 * k / 3.0, 1.0 / 3.0)
    assert res.nodes[0, 2] == pytest.approx(w0, rel=0.02)
    sig, _, _ = membranes.stresses(res.nodes, membranes.bundle(net))
    centre = (tri == 0).any(axis=1)
    assert float(np.mean(sig[centre])) == pytest.approx(n0, rel=0.04)


def test_a_sheared_membrane_is_a_tension_field_at_45_degrees() -> None:
    rng = np.random.default_rng(9)
    xy, tri, edge = _patch(rng, n=5)
    gamma = 1e-3
    f = np.array([[1.0, gamma / 2], [gamma / 2, 1.0]])
    x = np.c_[xy @ f.T, np.zeros(len(xy))]
    fixed = np.ones((len(xy), 3), bool)
    net = _net(xy, tri, x, fixed, [WALE, COURSE, SHEAR], DIAGONALS, np.array([0, 1, 2, 2]))
    sig, direction, _ = membranes.stresses(x, membranes.bundle(net))
    # Wagner: sigma_xx = sigma_yy = tau, sigma_1 = 2 tau, sigma_2 = 0, at 45 degrees
    tau = np.interp(gamma / 2, *SHEAR) / 2.0
    np.testing.assert_allclose(sig[:, 0], 2 * tau, rtol=2e-3)
    assert np.all(np.abs(sig[:, 1]) <= 2e-3 * sig[:, 0])
    np.testing.assert_allclose(np.abs(direction[:, :2] @ DIAGONALS[2]), 1.0, atol=1e-6)
    # no deformation whatever makes a compressive stress
    for _ in range(50):
        y = x + 0.3 * rng.standard_normal(x.shape)
        sig, _, _ = membranes.stresses(y, membranes.bundle(net))
        assert sig.min() >= -1e-9 * max(sig.max(), 1.0)


def _random_triangle(rng: np.random.Generator, onset: float):  # type: ignore[no-untyped-def]
    xy = np.array([[0.0, 0.0], [1.0, 0.1], [0.3, 0.9]]) + 0.1 * rng.standard_normal((3, 2))
    x = np.c_[xy, np.zeros(3)] * (1 + 0.4 * rng.uniform(-1, 1)) + 0.2 * rng.standard_normal((3, 3))
    return _net(xy, np.array([[0, 1, 2]]), x, np.zeros((3, 3), bool), [WALE, COURSE, SHEAR], DIAGONALS,
                np.array([0, 1, 2, 2]), onset), x


@pytest.mark.parametrize("onset", [0.0, 0.02])
def test_forces_tangent_and_compiled_twin_against_central_differences(onset: float) -> None:
    rng = np.random.default_rng(13)
    for _ in range(20):
        net, x = _random_triangle(rng, onset)
        data = membranes.bundle(net)
        forces, _ = membranes.membrane_forces(x, data)
        d = rng.standard_normal(x.shape) * 1e-7
        de = membranes.membrane_forces(x + d, data)[1] - membranes.membrane_forces(x - d, data)[1]
        assert de == pytest.approx(-2 * np.sum(forces * d), rel=1e-5, abs=1e-12)
        np.testing.assert_allclose(energy_state(net, x)[2], residual(net, x)[0], atol=1e-10)
        asm = Assembler(net, np.arange(9))
        r, energy, upper = asm.upper(x)
        assert energy == pytest.approx(membranes.membrane_forces(x, data)[1], rel=1e-12)
        k = asm.full(upper).toarray()
        np.testing.assert_allclose(k, fd_tangent(net, x, 1e-7), atol=1e-5 * max(np.abs(k).max(), 1.0))
        assert np.linalg.eigvalsh(k).min() >= -1e-9 * max(np.abs(k).max(), 1.0)  # convex: never negative


def test_the_relaxation_bound_covers_the_gershgorin_rows() -> None:
    rng = np.random.default_rng(17)
    for _ in range(200):
        net, x = _random_triangle(rng, 0.005)
        asm = Assembler(net, np.arange(9))
        _, _, upper = asm.upper(x)
        rows = np.abs(asm.full(upper).toarray()).sum(axis=1).reshape(3, 3)
        r, s = np.zeros((3, 3)), np.zeros((3, 3))
        membranes.relax_forces(x, membranes.bundle(net), r, s, False)
        assert np.all(rows <= s * (1 + 1e-9) + 1e-12), (rows, s)
        np.testing.assert_allclose(r, residual(net, x)[0], atol=1e-10)


def test_membranes_are_checked_naming_the_field() -> None:
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    base = dict(nodes=np.c_[xy, np.zeros(3)], edges=np.zeros((0, 2)), is_cable=[], rest_length=[], ea=[],
                membrane_laws=make_fibre_laws([SHEAR]), membrane_table=[[0]], membrane_weight=[[1.0]])
    ok = dict(membranes=[[0, 1, 2]], membrane_rest=xy[None], membrane_directions=[[[1.0, 0.0]]])
    build_network(**base, **ok)  # type: ignore[arg-type]
    with pytest.raises(NetworkError, match=r"membranes\[0\]\.nodes"):
        build_network(**base, **{**ok, "membranes": [[0, 1, 1]]})  # type: ignore[arg-type]
    with pytest.raises(NetworkError, match=r"membranes\[0\]\.rest"):
        build_network(**base, **{**ok, "membrane_rest": np.array([[[0, 0], [1, 1], [2, 2]]], float)})  # type: ignore[arg-type]
    with pytest.raises(NetworkError, match=r"membranes\[0\]\.directions\[0\]"):
        build_network(**base, **{**ok, "membrane_directions": [[[2.0, 0.0]]]})  # type: ignore[arg-type]
    with pytest.raises(NetworkError, match="at least one member"):
        build_network(nodes=np.c_[xy, np.zeros(3)], edges=np.zeros((0, 2)), is_cable=[], rest_length=[], ea=[])


def test_a_membrane_network_from_json_is_the_same_network() -> None:
    """The JSON front door (``knitshell formfind FILE.json``): a sheet of two triangles with a wale family and
    a diagonal, pinned on three corners, loaded at the fourth; the same solve as built in Python; bad fields
    named."""
    from core.engine.network import NetworkSpec, network_from_spec

    spec = {"nodes": [[0, 0, 0], [1.1, 0, 0], [1.1, 1.1, 0], [0, 1.1, 0]],
            "membranes": [{"nodes": [0, 1, 2], "rest": [[0, 0], [1, 0], [1, 1]],
                           "fibres": [{"direction": [1, 0], "law": 0}, {"direction": [1, 1], "law": 1}]},
                          {"nodes": [0, 2, 3], "rest": [[0, 0], [1, 1], [0, 1]],
                           "fibres": [{"direction": [0, 2], "law": 0}]}],
            "fibre_laws": [{"strain": [0, 1, 2], "tension": [0, 100, 400]}, {"strain": [0, 1], "tension": [0, 20]}],
            "supports": [{"node": 0}, {"node": 1}, {"node": 2}],
            "loads": [{"node": 3, "force": [-1.0, 1.0, -0.5]}]}
    net = network_from_spec(NetworkSpec.model_validate(spec))
    flat = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    tri = np.array([[0, 1, 2], [0, 2, 3]])
    r2 = math.sqrt(0.5)
    twin = build_network(nodes=net.nodes, edges=np.zeros((0, 2)), is_cable=[], rest_length=[], ea=[],
                         fixed=net.fixed, loads=net.loads, membranes=tri, membrane_rest=flat[tri],
                         membrane_directions=[[[1.0, 0.0], [r2, r2]], [[0.0, 1.0], [1.0, 0.0]]],
                         membrane_laws=make_fibre_laws([([0, 1, 2], [0, 100, 400]), ([0, 1], [0, 20])]),
                         membrane_table=[[0, 1], [0, -1]], membrane_weight=np.ones((2, 2)))
    np.testing.assert_allclose(net.membrane_area, [0.5, 0.5])
    assert net.membrane_table.tolist() == [[0, 1], [0, -1]]  # the second triangle's family padded, no law
    ours, theirs = (solve(n, options=SolverOptions(tolerance=1e-10)) for n in (net, twin))
    assert ours.converged and theirs.converged, (ours.message, theirs.message)
    np.testing.assert_array_equal(ours.nodes, theirs.nodes)
    # the padded family is absent: the second triangle has its wales (y here) alone
    np.testing.assert_allclose(membranes.bundle(net).coef[1, 0] @ flat[[0, 2, 3]], [0.0, 1.0], atol=1e-12)
    bad = {**spec, "membranes": [{**spec["membranes"][0], "fibres": [{"direction": [1, 0], "law": 5}]}]}
    with pytest.raises(NetworkError, match=r"membranes\[0\]\.fibres\[0\]\.law"):
        network_from_spec(NetworkSpec.model_validate(bad))
    with pytest.raises(NetworkError, match="fibre_laws"):
        network_from_spec(NetworkSpec.model_validate({**spec, "fibre_laws": []}))


def test_a_membrane_in_other_units_and_renumbered_is_the_same_solve() -> None:
    """Lengths x 2.5 and forces x 40 (``Network.scaled``), and the nodes renumbered: the same form."""
    rng = np.random.default_rng(21)
    xy, tri, edge = _patch(rng, n=5)
    fixed = np.zeros((len(xy), 3), bool)
    fixed[edge] = True
    loads = np.zeros((len(xy), 3))
    loads[~edge, 2] = -0.5
    x0 = np.c_[xy * 1.2, np.zeros(len(xy))]
    net = _net(xy, tri, x0, fixed, [WALE, COURSE, SHEAR], DIAGONALS, np.array([0, 1, 2, 2]), 0.005, loads)
    opts = SolverOptions(tolerance=1e-11, perturbation=(0.0, 0.0, -1e-3))
    base = solve(net, options=opts)
    assert base.converged, base.message
    big = solve(net.scaled(length=2.5, force=40.0), options=replace(opts, perturbation=(0.0, 0.0, -2.5e-3)))
    assert big.converged, big.message
    np.testing.assert_allclose(big.nodes, 2.5 * base.nodes, rtol=1e-7, atol=1e-7)
    perm = rng.permutation(len(xy))
    moved = solve(net.renumbered(perm), options=opts)
    np.testing.assert_allclose(moved.nodes[perm], base.nodes, rtol=1e-7, atol=1e-7)
