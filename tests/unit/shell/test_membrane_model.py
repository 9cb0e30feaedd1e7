"""The membrane as it is knitted (core.shell.model's triangle membrane), against what nobody here computed
for it: the knit's own curves, the knit plan's stitch count, the pavilion's parts by hand, the sewn darts'
geometry, and a von Mises truss's closed-form snap-through load for the gravity path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from core.engine.elements import membranes
from core.engine.laws import make_fibre_laws
from core.engine.mechanics import residual
from core.engine.network import build_network
from core.engine.solver import SolverOptions
from core.knit.plan import knit_plan
from core.shell.cable_net import cable_net
from core.shell.forms import along_gravity
from core.shell.materials import KnitCurve, KnitMaterial
from core.shell.model import ShellModel, build_model, dart_angles, dead_load, sewn_rest
from core.shell.pattern import strut_pattern
from core.shell.presets import preset


def _pavilion():  # type: ignore[no-untyped-def]
    design = preset("pavilion-2019")
    pattern = strut_pattern(design)
    return design, pattern, cable_net(pattern, design)


@pytest.mark.parametrize("strain", [0.3, 1.0, 2.2])
def test_a_triangle_patch_stretched_equibiaxially_carries_the_knits_own_curves(strain: float) -> None:
    """The default knit's fibre families (its curves less the diagonals' share, the diagonals 2 G each)
    under a uniform equibiaxial stretch: the tension per width on each side is the curve's at that strain."""
    knit = KnitMaterial()
    laws = make_fibre_laws(knit.fibre_tables())
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.37, 0.58]])
    tri = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    r2 = math.sqrt(0.5)
    directions = np.array([[1.0, 0.0], [0.0, 1.0], [r2, r2], [r2, -r2]])
    x = np.c_[xy * (1 + strain), np.zeros(5)]
    net = build_network(nodes=x, edges=np.zeros((0, 2)), is_cable=[], rest_length=[], ea=[],
                        fixed=np.ones((5, 3), bool), membranes=tri, membrane_rest=xy[tri],
                        membrane_directions=np.broadcast_to(directions, (4, 4, 2)), membrane_laws=laws,
                        membrane_table=np.tile([0, 1, 2, 2], (4, 1)), membrane_weight=np.ones((4, 4)))
    r, _, _ = residual(net, x)
    assert -r[[1, 2], 0].sum() == pytest.approx(float(knit.wale.at(strain)), rel=1e-9)  # the side x = 1
    assert -r[[2, 3], 1].sum() == pytest.approx(float(knit.course.at(strain)), rel=1e-9)  # the side y = 1
    np.testing.assert_allclose(r[4], 0.0, atol=1e-9 * float(knit.wale.at(strain)))  # uniform: in balance


def test_a_knit_breaks_within_its_yarns_elongation() -> None:
    with pytest.raises(ValueError, match="strength_wale"):
        KnitMaterial(strength_wale=8000.0)  # the default curve reaches 8 kN/m only at about 380 %
    with pytest.raises(ValueError, match="shear_rigidity"):
        KnitMaterial(course=KnitCurve(strain=(0.0, 1.0, 3.0), tension=(0.0, 10.0, 2000.0)), strength_course=100.0)


def test_the_dead_load_is_the_knit_plans_yarn_and_the_struts_by_hand() -> None:
    design, pattern, _ = _pavilion()
    dead = dead_load(pattern, design)
    plan = knit_plan(pattern, design).estimates()["total"]["yarn_g"]
    assert dead.body_yarn == pytest.approx(plan["body"] / 1000, rel=0.03)
    assert dead.pocket_yarn == pytest.approx(plan["pocket"] / 1000, rel=0.05)
    # by hand (the review's figures): 111 m of tube at 0.0633 kg/m, 90 sleeves of 10 g, 180 caps of 2 g
    assert dead.tubes == pytest.approx(111.0 * 0.0633, rel=0.01)
    assert dead.sleeves == pytest.approx(0.90) and dead.end_caps == pytest.approx(0.36)
    assert 4.0 <= dead.knit <= 4.2  # the knit plan's 4.09 kg
    model = build_model(pattern, cable_net(pattern, design), design)
    assert model.node_mass is not None
    assert float(model.node_mass.sum()) == pytest.approx(dead.total, rel=1e-12)
    assert -float(model.network.loads[:, 2].sum()) == pytest.approx(9.80665 * dead.total, rel=1e-12)


def test_the_darts_are_sewn_across_the_hub() -> None:
    design, pattern, net = _pavilion()
    dart = dart_angles(pattern)
    np.testing.assert_allclose(np.degrees(dart), 45.248, atol=0.01)  # the knit plan's three 45.2 degree darts
    rest = sewn_rest(pattern, net.nodes, net.triangles)
    petal = np.argmax(net.nodes @ pattern.axes.T, axis=1)
    for q, t in enumerate(net.triangles):
        for a, b in ((0, 1), (1, 2), (0, 2)):
            i, j = int(t[a]), int(t[b])
            sewn = float(np.linalg.norm(rest[q, b] - rest[q, a]))
            flat = float(np.linalg.norm(net.nodes[j] - net.nodes[i]))
            if petal[i] == petal[j]:
                assert sewn == pytest.approx(flat, rel=1e-12)
                continue
            # across a dart: the later petal's node turned back about the centre by the dart's angle
            first, later = (i, j) if (petal[j] - petal[i]) % 3 == 1 else (j, i)
            d = -dart[petal[first]]
            rot = np.array([[math.cos(d), -math.sin(d)], [math.sin(d), math.cos(d)]])
            assert sewn == pytest.approx(float(np.linalg.norm(rot @ net.nodes[later] - net.nodes[first])), rel=1e-9)
            assert sewn < flat
    across = [float(np.linalg.norm(rest[q, 1] - rest[q, 0])) for q, t in enumerate(net.triangles)
              if petal[t[0]] != petal[t[1]]]
    assert across and 0.6 <= min(across) and max(across) <= 0.95  # the review's 0.66-0.93 m sewn


def _von_mises(p_ref: float) -> tuple[ShellModel, float]:
    """Two pin-ended bars from (-a, 0, 0) and (a, 0, 0) to an apex at height h that moves vertically alone,
    loaded by ``p_ref`` down at the apex; and its closed-form limit load (the largest P on the equilibrium
    path P(y) = 2 EA (L0 - L) / L0 y / L, L = sqrt(a^2 + y^2), maximized over 0 < y < h by scipy)."""
    a, h, ea = 1.0, 0.3, 1e4
    l0 = math.hypot(a, h)

    def load(y: float) -> float:
        length = math.hypot(a, y)
        return 2 * ea * (l0 - length) / l0 * y / length

    best = minimize_scalar(lambda y: -load(y), bounds=(0.0, h), method="bounded", options={"xatol": 1e-12})
    fixed = np.ones((3, 3), bool)
    fixed[2, 2] = False
    loads = np.zeros((3, 3))
    loads[2, 2] = -p_ref
    net = build_network(nodes=[(-a, 0, 0), (a, 0, 0), (0, 0, h)], edges=[(0, 2), (1, 2)], is_cable=False,
                        rest_length=l0, ea=ea, fixed=fixed, loads=loads)
    return ShellModel(network=net, perturbation=np.zeros((3, 3)), n_struts=2), -float(best.fun)


def test_the_gravity_path_reports_a_von_mises_trusss_snap_through_load() -> None:
    p_limit = _von_mises(1.0)[1]
    model, _ = _von_mises(1.25 * p_limit)
    res = along_gravity(model, SolverOptions(tolerance=1e-10))
    snap, standing = res.extra["snap_through_load"], res.extra["standing_load"]
    assert snap is not None and standing < snap
    assert standing <= 0.8 * (1 + 1e-9) <= snap  # the limit at 0.8 of the load, bracketed...
    assert snap - standing <= 0.1 / 16 + 1e-12  # ...to a sixteenth of a step
    assert res.converged and res.nodes[2, 2] < 0.0  # past it, the apex snapped through below the supports


def test_a_shell_whose_whole_weight_stands_reports_no_snap() -> None:
    model, _ = _von_mises(0.5 * _von_mises(1.0)[1])
    res = along_gravity(model, SolverOptions(tolerance=1e-10))
    assert res.extra["snap_through_load"] is None and res.extra["standing_load"] == 1.0
    assert res.converged and res.nodes[2, 2] > 0.0


@pytest.mark.parametrize("h", [None, 0.3])
def test_the_knit_along_every_strut_is_in_the_triangles(h: float | None) -> None:
    """The strip of knit from pocket to pocket along each strut (width 0 in the bar net at level 0) lies in
    the membrane's triangles: every point of every strut's flat line is inside one, at level 0 and at a
    resolution level."""
    from core.shell.cable_net import locate

    design = preset("pavilion-2019").model_copy(update={"membrane_resolution": h})
    pattern = strut_pattern(design)
    net = cable_net(pattern, design)
    t = np.linspace(0.0, 1.0, 41)[1:-1]
    for k in range(pattern.n_struts):
        a, b = pattern.ends[2 * k], pattern.ends[2 * k + 1]
        points = a + t[:, None] * (b - a)
        assert np.all(locate(points, net.nodes, net.triangles) >= 0), k
    model = build_model(pattern, net, design)
    assert model.triangles and len(model.network.membranes) == len(net.triangles)
    rest = sewn_rest(pattern, net.nodes, net.triangles)
    u, v = rest[:, 1] - rest[:, 0], rest[:, 2] - rest[:, 0]
    area = 0.5 * np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    np.testing.assert_allclose(membranes.bundle(model.network).area, area, rtol=1e-12)


def test_a_plied_knit_is_the_same_knit_with_its_loads_and_mass_times_the_plies() -> None:
    """``plies`` 2 is the knit written out by hand with its curves, strengths and shear doubled and a yarn of twice
    the denier: the same membrane forces at every state, the same node masses and the knit plan's body yarn
    doubled (the pocket yarn as it was)."""
    design, pattern, net = _pavilion()
    knit = design.knit
    by_hand = KnitMaterial(
        wale=KnitCurve(strain=knit.wale.strain, tension=tuple(2 * t for t in knit.wale.tension)),
        course=KnitCurve(strain=knit.course.strain, tension=tuple(2 * t for t in knit.course.tension)),
        strength_wale=2 * knit.strength_wale, strength_course=2 * knit.strength_course,
        shear_rigidity=2 * knit.shear_rigidity, areal_mass=2 * knit.areal_mass)
    plied = design.model_copy(update={"knit": knit.model_copy(update={"plies": 2.0})})
    heavier = design.model_copy(update={"knit": by_hand, "machine": design.machine.model_copy(
        update={"body_denier": 2 * design.machine.body_denier})})
    a, b, one = (build_model(pattern, net, d) for d in (plied, heavier, design))
    assert a.node_mass is not None and b.node_mass is not None and one.node_mass is not None
    np.testing.assert_allclose(a.node_mass, b.node_mass, rtol=1e-12)
    assert a.node_mass.sum() > one.node_mass.sum() + 0.9 * dead_load(pattern, design).body_yarn
    rng = np.random.default_rng(3)
    x = a.network.nodes + rng.normal(scale=0.05, size=a.network.nodes.shape)
    ra, rb = residual(a.network, x)[0], residual(b.network, x)[0]
    np.testing.assert_allclose(ra, rb, atol=1e-9 * np.abs(rb).max())
    yarn = [knit_plan(pattern, d).estimates()["total"]["yarn_g"] for d in (plied, design)]
    assert yarn[0]["body"] == pytest.approx(2 * yarn[1]["body"])
    assert yarn[0]["pocket"] == pytest.approx(yarn[1]["pocket"])
    with pytest.raises(ValueError, match="plies"):
        KnitMaterial(plies=0.5)
    # the pocket yarn plied: its yarn in the knit plan and the dead load doubled, the body's as it was
    pockets = design.model_copy(update={"pocket_yarn": design.pocket_yarn.model_copy(update={"plies": 2.0})})
    doubled = knit_plan(pattern, pockets).estimates()["total"]["yarn_g"]
    assert doubled["pocket"] == pytest.approx(2 * yarn[1]["pocket"])
    assert doubled["body"] == pytest.approx(yarn[1]["body"])
    assert dead_load(pattern, pockets).pocket_yarn == pytest.approx(2 * dead_load(pattern, design).pocket_yarn)
    # and the pocket check uses the plied pocket yarn: twice its capacity
    from core.shell.structure import _Checks

    plain, both = (_Checks(d, pattern, net, build_model(pattern, net, d)) for d in (design, pockets))
    assert both.pocket_capacity == pytest.approx(2 * plain.pocket_capacity)
