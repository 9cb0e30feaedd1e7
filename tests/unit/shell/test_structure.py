"""The physical model and the structure stage, against sources nobody here wrote: the physics
notes' section figures and Euler loads, OpenSees on the same loaded shell, and the verdict on the
physical pavilion (which does not stand in this model: the verdict must say so)."""

from __future__ import annotations

import numpy as np
import pytest

from core.engine.solver import SolverOptions, solve
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.shell.materials import StrutSection
from core.shell.presets import PRESETS, preset
from core.shell.structure import DEMANDS
from core.types import GRAVITY
from tests.support.opensees import solve_opensees


def test_the_carbon_tube_has_the_notes_section_and_euler_loads() -> None:
    """Physics notes: A = 40.8 mm^2, I = 868 mm^4, pin-ended Euler 1,080-1,410 N at 0.89 m and
    293-381 N at 1.71 m for E = 100-130 GPa."""
    for e, at_089, at_171 in ((100e9, 1080.0, 293.0), (130e9, 1410.0, 381.0)):
        tube = StrutSection(youngs_modulus=e, sleeve_knockdown=1.0)
        assert tube.area == pytest.approx(40.8e-6, rel=2e-3)
        assert tube.second_moment == pytest.approx(868e-12, rel=2e-3)
        assert float(tube.euler_load(0.89)) == pytest.approx(at_089, rel=5e-3)
        assert float(tube.euler_load(1.71)) == pytest.approx(at_171, rel=5e-3)
    assert float(StrutSection(sleeve_knockdown=0.5).euler_load(1.0)) == pytest.approx(
        0.5 * float(StrutSection(sleeve_knockdown=1.0).euler_load(1.0)))


def test_a_loaded_knit_membrane_agrees_with_opensees() -> None:
    """A knit patch stretched 50 % on its J-curve, clamped at its edge, pushed out of its plane by
    3 N at every interior node (a large, non-linear deflection): the engine's static solve and
    OpenSees' agree on displacements, member forces and reactions. (The physical pavilion's own
    load cases do not converge in this model, see docs/studies/structure.md, so the peer is held to a
    membrane that stands.)"""
    from scipy.spatial import Delaunay

    from core.engine.laws import make_laws
    from core.engine.mechanics import residual
    from core.engine.network import build_network
    from core.shell.materials import j_curve
    from core.shell.model import tributary_widths

    n = 6
    xy = np.array([(i / n, j / n) for i in range(n + 1) for j in range(n + 1)])
    tri = Delaunay(xy).simplices
    edges = np.unique(np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    width = tributary_widths(xy, edges, tri)
    keep = width > 0
    edges, width = edges[keep], width[keep]
    wale, course = j_curve(200.0), j_curve(100.0)
    phi = np.arctan2(np.abs(xy[edges[:, 1], 1] - xy[edges[:, 0], 1]), np.abs(xy[edges[:, 1], 0] - xy[edges[:, 0], 0]))
    laws = make_laws([(wale.strain, wale.tension), (course.strain, course.tension)], np.tile([0, 1], (len(edges), 1)),
                     np.c_[width * np.cos(phi) ** 2, width * np.sin(phi) ** 2])
    x0 = np.c_[1.5 * xy, np.zeros(len(xy))]
    boundary = (xy < 1e-9).any(axis=1) | (xy > 1 - 1e-9).any(axis=1)
    fixed = np.zeros((len(xy), 3), bool)
    fixed[boundary] = True
    rest = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1)
    loads = np.zeros_like(x0)
    loads[~boundary, 2] = 3.0
    net = build_network(nodes=x0, edges=edges, is_cable=True, rest_length=rest, ea=1.0, fixed=fixed, laws=laws)
    ours = solve(net.with_loads(loads), options=SolverOptions(tolerance=1e-12))
    assert ours.converged, ours.message
    x, forces, reactions = solve_opensees(net, x0, loads)
    disp_ours, disp_ops = ours.nodes - x0, x - x0
    scale = np.abs(disp_ops).max()
    assert scale > 0.05  # a large deflection: the laws' non-linearity and the geometry's both count
    assert np.abs(disp_ours - disp_ops).max() <= 1e-6 * scale
    assert np.abs(ours.forces - forces).max() <= 1e-6 * np.abs(forces).max()
    r, _, _ = residual(net.with_loads(loads), ours.nodes)
    assert np.abs(-r[boundary] - reactions[boundary]).max() <= 1e-6 * np.abs(reactions[boundary]).max()


@pytest.fixture(scope="module")
def standing() -> object:
    """The pavilion's layout with a knit stiff enough (3,000 N/m at 100 %) to stand under its weight
    (apex about 3.4 m; its struts then exceed their Euler loads, which the peer does not judge)."""
    from core.shell.materials import KnitMaterial, j_curve

    knit = KnitMaterial(wale=j_curve(3000.0), course=j_curve(1500.0))
    # the bar net: the OpenSees peer below is corotational trusses (the triangles have their own, tri31)
    return evaluate(Design(**{**PRESETS["pavilion-2019"], "knit": knit, "membrane_element": "bars",
                              "footing": {"kind": "pin"}}),
                    compute=Compute.FORM)


@pytest.mark.slow
def test_the_form_found_pavilions_self_weight_case_agrees_with_opensees(standing) -> None:  # type: ignore[no-untyped-def]
    """The structure stage's self-weight case (1.35 G) on the form-found physical pavilion (found
    under its weight), solved by the engine and by OpenSees from the same state: displacements,
    member forces and foot reactions agree to 1e-6. Nodes resting on the ground throughout are held
    in z in OpenSees, and the ground must push on them there. (The push and apex cases move this
    near-mechanism by metres onto new ground contacts, which OpenSees without contact cannot follow.)"""
    from core.engine.mechanics import residual

    assert standing.result.converged and standing.metrics["apex_height"] > 3.0
    x0 = standing.result.nodes
    base = standing.model.network.at(x0)
    weight = np.zeros_like(x0)
    weight[:, 2] = -GRAVITY * standing.model.node_mass
    loads = 1.35 * weight
    loads[~base.free] = 0.0
    ours = solve(base.with_loads(loads), options=SolverOptions(tolerance=1e-12, newton_start=1.0,
                                                                max_newton_iterations=60))
    assert ours.converged, ours.message
    resting = base.free[:, 2] & (x0[:, 2] <= 1e-9) & (ours.nodes[:, 2] <= 1e-9)
    x, forces, reactions = solve_opensees(base, x0, loads, held=np.where(base.free, base.loads, 0.0),
                                          on_ground=resting)
    disp_ours, disp_ops = ours.nodes - x0, x - x0
    scale = np.abs(disp_ops).max()
    assert scale > 1e-2
    assert np.abs(disp_ours - disp_ops).max() <= 1e-6 * scale
    assert np.abs(ours.forces - forces).max() <= 1e-6 * np.abs(forces).max()
    assert np.all(reactions[resting, 2] >= 0.0)
    r, _, _ = residual(base.with_loads(loads), ours.nodes)
    feet = standing.pattern.feet
    assert np.abs(-r[feet] - reactions[feet]).max() <= 1e-6 * np.abs(reactions[feet]).max()


@pytest.mark.slow
def test_more_wale_wise_than_course_wise_stretch_stands_taller() -> None:
    """Paper Fig. 5, in the physical model (weightless, as the paper's form-finding)."""
    base = {**PRESETS["pavilion-2019"], "self_weight": False}
    wale = evaluate(Design(**{**base, "course_stretch": 1.8, "wale_stretch": 2.2}), compute=Compute.FORM)
    course = evaluate(Design(**{**base, "course_stretch": 2.2, "wale_stretch": 1.9}), compute=Compute.FORM)
    assert wale.metrics["converged"] and course.metrics["converged"]
    assert wale.metrics["apex_height"] > course.metrics["apex_height"]


@pytest.fixture(scope="module")
def physical() -> object:
    """The pavilion as knitted on pinned feet (its sockets taken out)."""
    return evaluate(Design(**{**PRESETS["pavilion-2019"], "footing": {"kind": "pin"}}), compute=Compute.STRUCTURE)


@pytest.mark.slow
def test_the_pinned_pavilion_does_not_pass_as_standing(physical) -> None:  # type: ignore[no-untyped-def]
    """The pavilion as knitted (triangles, the hub sewn, its true weight) on pins snaps through along its gravity
    path at a small share of its weight and comes down onto the floor: the verdict must say so, report no
    demand from the collapsed cases and a load factor of 0 (1.35 G fails), with finite numbers."""
    m = physical.metrics
    assert m["stage"] == "structure"
    assert m["form_path"].startswith("weightless form, then gravity")
    assert m["snap_through_load"] is not None and 0.0 < m["standing_load"] < m["snap_through_load"] < 1.0
    assert m["apex_height"] < 2.0
    assert m["on_floor"] > 0 and m["above_ground"] is False
    assert any("on the floor" in r for r in physical.reasons) and any("collapsed" in r for r in physical.reasons)
    assert m["structurally_sound"] is False and m["feasible"] is False and m["verdict"] == "infeasible"
    assert any("openings too low" in r for r in physical.reasons)
    assert m["load_factor"] == 0.0  # not even its own weight, less 1.35 G
    # load cases from the collapsed form would report demands of a state no builder designs for: none run
    assert "load_cases" not in m and any("does not stand under its own weight" in r for r in physical.reasons)
    for key in DEMANDS:
        assert m.get(key) is None, key
    assert m["dead_load"] == pytest.approx(GRAVITY * sum(v for k, v in m["dead_load_parts"].items()
                                                         if k.endswith("_kg") and k != "total_kg"))
    # physical forces: the struts carry newtons to hundreds of newtons, not the linear model's 173 kN
    assert 1.0 < m["max_strut_compression"] < 2000.0


def test_feasible_is_only_the_physical_models_sound_structure_stage() -> None:
    """The verdict's rule: every stage and model with no failing check, and what each may promise."""
    from core.shell.evaluation import verdict

    physical, linear = preset("study-1-10").model_copy(update={"membrane_model": "physical"}), preset("study-1-10")
    assert verdict(physical, "structure", True, []) == "feasible"
    assert verdict(physical, "structure", True, ["openings too low"]) == "infeasible"
    assert verdict(physical, "structure", None, []) == "form only"  # the stage did not judge it
    assert verdict(physical, "form", None, []) == "form only"
    assert verdict(linear, "structure", True, []) == "form only"  # abstract springs never promise it stands
    assert verdict(linear, "fabrication", None, []) == "layout only"
    assert verdict(linear, "pattern", None, ["x"]) == "infeasible"


def test_abstract_stiffnesses_never_make_a_structural_verdict() -> None:
    """The linear sketch model is "form only" at every stage: its load cases run, but its springs are abstract,
    so it gets no structural verdict and is never "feasible"."""
    ev = evaluate(preset("pavilion-2019-linear"), compute=Compute.STRUCTURE)
    assert ev.metrics["structurally_sound"] is None and ev.metrics["feasible"] is False
    assert ev.metrics["verdict"] == "form only" and not ev.reasons
    assert ev.structure is not None and any("abstract stiffnesses" in r for r in ev.structure.reasons)
    assert "abstract" in ev.verdict_text()
    form = evaluate(preset("pavilion-2019-linear"), compute=Compute.FORM)
    assert form.metrics["verdict"] == "form only" and form.metrics["feasible"] is False
    assert "structure stage was not computed" not in form.verdict_text()  # the model is why, not the stage
    # a failing check makes it infeasible, with the reason
    low = evaluate(preset("pavilion-2019-linear").model_copy(update={"required_opening_height": 10.0}))
    assert low.metrics["verdict"] == "infeasible" and any("openings too low" in r for r in low.reasons)
    # the layout stages promise the layout only
    assert evaluate(preset("pavilion-2019-linear"), compute=Compute.FABRICATION).metrics["verdict"] == "layout only"


@pytest.fixture(scope="module")
def stiff_triangles() -> object:
    """The pavilion as knitted with a knit stiff enough (3,000 N/m at 100 %) to stand under its whole weight."""
    from core.shell.materials import KnitMaterial, j_curve

    knit = KnitMaterial(wale=j_curve(3000.0), course=j_curve(1500.0))
    return evaluate(Design(**{**PRESETS["pavilion-2019"], "knit": knit}), compute=Compute.STRUCTURE)


@pytest.mark.slow
def test_demands_come_only_from_standing_states(stiff_triangles) -> None:  # type: ignore[no-untyped-def]
    """A case that stands reports its demands; one that does not reports none, but the last share of its load
    at which the shell stood and the demands there; the worst demands are over the standing cases; the load
    factor is the largest gravity multiple it stood under, at least 1.35 when the 1.35 G case stands."""
    m = stiff_triangles.metrics
    assert m["snap_through_load"] is None and m["standing_load"] == 1.0 and m["on_floor"] == 0
    assert m["form_path"].startswith("weightless form with the feet free to turn, the struts set into their sockets")
    cases = m["load_cases"]
    standing = {n: c for n, c in cases.items() if c["stands"]}
    failed = {n: c for n, c in cases.items() if not c["stands"]}
    assert standing, "a stiff knit stands under some case"
    for c in standing.values():
        assert all(c[key] is not None and np.isfinite(c[key]) for key in DEMANDS)
    for c in failed.values():
        assert all(c[key] is None for key in DEMANDS) and c["why"]
        assert 0.0 <= c["last_standing_level"] < 1.0
        if c["last_standing_level"] > 0.0:
            assert set(c["demands_at_last_standing"]) == set(DEMANDS)
    for key in DEMANDS:
        assert m[key] == pytest.approx(max(c[key] for c in standing.values())), key
    if cases["self_weight"]["stands"]:
        assert m["load_factor"] >= 1.35
    else:
        assert m["load_factor"] == 0.0


@pytest.fixture(scope="module")
def socketed() -> object:
    """The pavilion as built: the knit as knitted, its feet in sockets in 10 kg bases (the preset)."""
    return evaluate(preset("pavilion-2019"), compute=Compute.STRUCTURE)


@pytest.mark.slow
def test_the_socketed_pavilion_stands_under_its_weight_and_says_what_it_lacks(socketed) -> None:  # type: ignore[no-untyped-def]
    """On sockets the pavilion passes the gravity path's limit points onto branches that stand (on pins the same
    path ends in a heap on the floor), so it stands under its weight, off the floor, with a positive-definite
    tangent; it is not sound, and the verdict names why: its openings are too low, load cases fail, it is a
    near-mechanism, and its 10 kg bases slide and tip under the knit's pull on the feet. Demands come only from
    the standing cases; the footing checks are among them."""
    m = socketed.metrics
    assert m["standing_load"] == 1.0 and m["snap_through_load"] is not None and m["on_floor"] == 0
    assert "snapped through" in m["form_path"] and "where it stands" in m["form_path"]
    assert m["stable"] is True and m["above_ground"] is True
    assert 2.0 < m["apex_height"] < 4.9  # below its weightless 4.93 m
    cases = m["load_cases"]
    assert cases["self_weight"]["stands"] is True and m["load_factor"] >= 1.35
    assert m["structurally_sound"] is False and m["feasible"] is False
    standing = [c for c in cases.values() if c["stands"]]
    for key in ("max_socket_moment", "max_footing_utilization", "max_slide_utilization", "max_tip_utilization"):
        assert m[key] == pytest.approx(max(c[key] for c in standing)), key
    assert 0.0 < m["max_socket_utilization"] < 1.0  # the sockets hold, the bases do not
    assert m["max_footing_utilization"] > 1.0 and any("a base" in r for r in socketed.reasons)
    assert any("openings too low" in r for r in socketed.reasons)
    # the engine's own reactions, foot and anchor together: the bases carry the weight of every free node
    # (1.35 G; the feet's own share goes straight into their supports) in the self-weight case
    case = socketed.structure.cases[0]
    model = socketed.model
    free = ~model.network.fixed.all(axis=1)
    assert case.reactions[:, 2].sum() == pytest.approx(1.35 * GRAVITY * model.node_mass[free].sum(), rel=1e-6)
