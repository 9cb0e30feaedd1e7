"""Membrane resolution levels: the quality mesh of the same membrane, its symmetry, its pockets, and the
Richardson estimate of a metric's discretization error."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError
from scipy.spatial import cKDTree

from core.shell.cable_net import cable_net, resolution_ladder
from core.shell.design import MAX_MEMBRANE_NODES
from core.shell.metrics import richardson
from core.shell.model import build_model, pocket_ties, tributary_widths
from core.shell.pattern import strut_pattern
from core.shell.presets import preset


def _area(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _inside_any(points: np.ndarray, xy: np.ndarray, tri: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Brute force, written here: is each point in (or on) one of the triangles?"""
    out = np.zeros(len(points), bool)
    for t in tri:
        a, b, c = xy[t]
        d = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        l1 = ((points[:, 0] - a[0]) * (c[1] - a[1]) - (points[:, 1] - a[1]) * (c[0] - a[0])) / d
        l2 = ((b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0])) / d
        out |= (l1 >= -tol) & (l2 >= -tol) & (1 - l1 - l2 >= -tol)
    return out


@pytest.fixture(scope="module")
def pavilion():
    design = preset("pavilion-2019")
    pattern = strut_pattern(design)
    return design, pattern, cable_net(pattern, design)


@pytest.mark.parametrize("h", [0.2, 0.08])
def test_a_level_meshes_the_same_membrane_finer(pavilion, h: float) -> None:
    design, pattern, coarse = pavilion
    fine = cable_net(pattern, design.model_copy(update={"membrane_resolution": h}))
    # every strut end is a node, in its place, and the further nodes come after them
    np.testing.assert_array_equal(fine.nodes[:len(pattern.ends)], pattern.ends)
    assert fine.n_nodes > 2 * coarse.n_nodes
    # the same membrane: the same flat area, every fine triangle inside a level-0 triangle
    areas = _area(fine.nodes, fine.triangles)
    assert np.all(areas > 0), "every triangle counter-clockwise, none degenerate"
    np.testing.assert_allclose(areas.sum(), np.abs(_area(coarse.nodes, coarse.triangles)).sum(), rtol=1e-12)
    centroids = fine.nodes[fine.triangles].mean(axis=1)
    assert _inside_any(centroids, coarse.nodes, coarse.triangles).all()
    # a conforming mesh: no edge in more than two triangles, every node in a triangle
    e = np.sort(np.vstack([fine.triangles[:, [0, 1]], fine.triangles[:, [1, 2]], fine.triangles[:, [2, 0]]]), axis=1)
    _, count = np.unique(e, axis=0, return_counts=True)
    assert count.max() == 2
    assert len(np.unique(fine.triangles)) == fine.n_nodes
    # edges about h long at most; quality away from level 0's corners
    lengths = fine.rest_length
    assert lengths.max() < 1.5 * max(h, 1e-9) + 1e-12 or h > np.median(coarse.rest_length)
    sides = np.linalg.norm(fine.nodes[fine.triangles] - fine.nodes[np.roll(fine.triangles, 1, axis=1)], axis=2)
    cos = (np.roll(sides, 1, axis=1) ** 2 + np.roll(sides, 2, axis=1) ** 2 - sides**2) / (
        2 * np.roll(sides, 1, axis=1) * np.roll(sides, 2, axis=1))
    smallest = np.degrees(np.arccos(np.clip(cos, -1, 1))).min(axis=1)
    assert np.percentile(smallest, 10) >= 28.0


def test_a_level_keeps_the_n_fold_symmetry(pavilion) -> None:
    design, pattern, _ = pavilion
    fine = cable_net(pattern, design.model_copy(update={"membrane_resolution": 0.1}))
    turn = 2 * math.pi / len(pattern.axes)
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    dist, _ = cKDTree(fine.nodes).query(fine.nodes @ rot.T)
    assert dist.max() < 1e-9
    assert len(np.unique(np.round(fine.nodes, 9), axis=0)) == fine.n_nodes, "no two nodes in one place"


def test_tributary_widths_share_out_the_membrane_on_a_level(pavilion) -> None:
    """The cotangent widths, worked out here angle by angle, sum (times the edge lengths) to twice the
    area: sum_i cot(a_i) L_i^2 = 4 A in every triangle. The shell's widths are those, but where an
    obtuse angle faces a boundary edge (1 % of the length instead of a negative width)."""
    design, pattern, _ = pavilion
    fine = cable_net(pattern, design.model_copy(update={"membrane_resolution": 0.1}))
    xy, tri = fine.nodes, fine.triangles
    edges = np.unique(np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1), axis=0)
    index = {tuple(e): k for k, e in enumerate(edges.tolist())}
    raw = np.zeros(len(edges))
    for t in tri:
        for k in range(3):
            a, b, c = t[k], t[(k + 1) % 3], t[(k + 2) % 3]
            u, v = xy[b] - xy[a], xy[c] - xy[a]
            angle = math.atan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v)
            raw[index[tuple(sorted((int(b), int(c))))]] += 0.5 * np.linalg.norm(xy[c] - xy[b]) / math.tan(angle)
    length = np.linalg.norm(xy[edges[:, 1]] - xy[edges[:, 0]], axis=1)
    np.testing.assert_allclose((raw * length).sum(), 2 * _area(xy, tri).sum(), rtol=1e-12)
    w = tributary_widths(xy, edges, tri)
    ok = raw >= 0
    np.testing.assert_allclose(w[ok], raw[ok], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(w[~ok], 0.01 * length[~ok])
    assert ok.mean() > 0.95


@pytest.mark.slow
def test_nodes_inside_a_pocket_are_tied_to_its_strut_end(pavilion) -> None:
    design, pattern, _ = pavilion
    machine = design.machine
    fine = cable_net(pattern, design.model_copy(update={"membrane_resolution": 0.01}))
    ties = pocket_ties(pattern, fine, design)
    assert len(ties) > 0
    for e, node in ties[:50]:
        k = e // 2
        u = pattern.ends[2 * k + 1] - pattern.ends[2 * k]
        u /= np.linalg.norm(u)
        rel = fine.nodes[node] - pattern.ends[e]
        assert abs(rel @ u) <= machine.pocket_length / 2 + 1e-12
        assert abs(rel[0] * u[1] - rel[1] * u[0]) <= machine.pocket_width / 2 + 1e-12
    for element in ("triangles", "bars"):
        model = build_model(pattern, fine, design.model_copy(update={"membrane_resolution": 0.01,
                                                                     "membrane_element": element}))
        assert model.n_ties == len(ties)
        np.testing.assert_array_equal(model.network.edges[pattern.n_struts:pattern.n_struts + len(ties)], ties)
    assert model.network.edges[model.cables].min() >= 0
    # coarser than the pockets: no node inside one
    coarse = cable_net(pattern, design.model_copy(update={"membrane_resolution": 0.2}))
    assert len(pocket_ties(pattern, coarse, design)) == 0


def test_the_ladder_halves_down_to_the_asked_level(pavilion) -> None:
    _, _, coarse = pavilion
    ladder = resolution_ladder(0.02, coarse)
    assert ladder[-1] == 0.02
    np.testing.assert_allclose(np.array(ladder[:-1]) / np.array(ladder[1:]), 2.0)
    assert 2 * ladder[0] >= 0.5 * np.median(coarse.rest_length)


def test_resolution_needs_the_physical_model_and_a_bounded_mesh() -> None:
    with pytest.raises(ValidationError, match="membrane_resolution: needs membrane_model 'physical'"):
        preset("pavilion-2019-linear").model_copy(update={"membrane_resolution": 0.1}).model_validate(
            {**preset("pavilion-2019-linear").model_dump(), "membrane_resolution": 0.1})
    with pytest.raises(ValidationError, match=f"more than {MAX_MEMBRANE_NODES:,}"):
        type(preset("pavilion-2019")).model_validate({**preset("pavilion-2019").model_dump(),
                                                       "membrane_resolution": 0.006})
    with pytest.raises(ValidationError, match="membrane_resolution"):
        type(preset("pavilion-2019")).model_validate({**preset("pavilion-2019").model_dump(),
                                                       "membrane_resolution": 0.001})


@pytest.mark.parametrize("p", [1.0, 2.0, 1.5])
def test_richardson_recovers_a_known_limit_and_order(p: float) -> None:
    """f(h) = 3 + 0.7 h^p on h = 0.4, 0.2, 0.1: the order p and the limit 3 exactly."""
    values = [3.0 + 0.7 * h**p for h in (0.4, 0.2, 0.1)]
    est = richardson(values)
    assert est.order == pytest.approx(p, rel=1e-9)
    assert est.value == pytest.approx(3.0, abs=1e-12)
    assert est.error == pytest.approx(0.7 * 0.1**p, rel=1e-9)


def test_richardson_without_an_order_falls_back_to_the_last_change() -> None:
    est = richardson([1.0, 1.2, 1.1])  # oscillating
    assert est.order is None and est.error == pytest.approx(0.1)
    est = richardson([2.0, 2.5])
    assert est.order is None and est.error == pytest.approx(0.5)


def test_a_coarse_form_carries_onto_a_finer_level_exactly_where_it_is_affine(pavilion) -> None:
    """Interpolation on the coarse flat triangles reproduces any affine map of the flat membrane (here a
    tilt, a stretch and a lift) at every node of the finer level, the boundary's included."""
    from core.shell.forms import interpolate

    design, pattern, coarse = pavilion
    fine = cable_net(pattern, design.model_copy(update={"membrane_resolution": 0.1}))
    a = np.array([[1.2, 0.1, 0.3], [-0.2, 0.9, -0.4]])

    def affine(xy: np.ndarray) -> np.ndarray:
        return xy @ a + np.array([0.5, -0.1, 2.0])

    np.testing.assert_allclose(interpolate(coarse, affine(coarse.nodes), fine), affine(fine.nodes), atol=1e-12)


@pytest.mark.slow
def test_a_finer_level_is_found_by_newton_from_the_coarser_form() -> None:
    """The weightless physical pavilion at 0.05 m (7,122 nodes) through 0.1 m: the finest level converges
    from the interpolated coarser form in Newton steps alone (relaxation from the flat start needs more
    than 2 minutes there), though slack knit leaves parts of the refined membrane with no stiffness
    (the tangent's diagonal floor, newton.SINGULAR_FLOOR); nothing finer than asked is computed."""
    from core.shell.evaluation import evaluate

    # the bar net: the level strategy measured on the model it was tuned on (the triangles' levels are
    # issue-sized work of their own: benchmarks.resolution)
    design = preset("pavilion-2019").model_copy(update={"self_weight": False, "membrane_resolution": 0.05,
                                                        "membrane_element": "bars"})
    ev = evaluate(design, compute="form")
    assert [lv.net.resolution for lv in ev.levels] == [None, 0.1, 0.05]
    assert all(lv.result.converged for lv in ev.levels), [lv.result.message for lv in ev.levels]
    finest = ev.levels[-1].result
    # measured: 0 relaxation and 117 Newton steps (pocket ties as stiff as the shortest strut; at most 100 with ties as
    # stiff as a whole tube), well inside the level's REFINED_NEWTON_STEPS
    assert finest.iterations <= 10 and finest.newton_iterations <= 150, (finest.iterations, finest.newton_iterations)
    assert finest.residual_rel <= 1e-9
    assert ev.metrics["apex_height_error"] > 0 and ev.metrics["membrane_nodes"] == 7122


@pytest.mark.slow
def test_a_level_keeps_newtons_state_when_relaxation_ends_farther(monkeypatch: pytest.MonkeyPatch) -> None:
    """A level whose Newton from the coarser form does not converge relaxes from the same start; when that
    ends farther from equilibrium than Newton got, the level is Newton's state, not converged, and its
    message says so (measured at 17,826 nodes: Newton 4.7e-9, relaxation 0.88). Here Newton gets 45
    steps and the relaxation one, at 0.2 m (561 nodes): Newton ends at 0.69 there, relaxation at 0.96 (0.21.0; the
    stalled Newton's residual wanders between 0.7 and 1 with the step budget)."""
    from dataclasses import replace

    from core.engine.solver import Status
    from core.shell import evaluation, forms

    polished, relaxed = [], []
    newton, solve = forms.polish, forms.solve

    def count_newton(*args, **kwargs):
        polished.append(newton(*args, **kwargs))
        return polished[-1]

    def short_relaxation(net, *, options):
        if options.perturbation is not None:  # level 0 from the flat start
            return solve(net, options=options)
        relaxed.append(solve(net, options=replace(options, max_iterations=1)))
        return relaxed[-1]

    monkeypatch.setattr(forms, "LEVEL_NEWTON_STEPS", 45)
    monkeypatch.setattr(forms, "polish", count_newton)
    monkeypatch.setattr(forms, "solve", short_relaxation)
    design = preset("pavilion-2019").model_copy(update={"self_weight": False, "membrane_resolution": 0.2,
                                                        "membrane_element": "bars"})
    ev = evaluation.evaluate(design, compute="form")
    assert [lv.net.resolution for lv in ev.levels] == [None, 0.2]
    assert len(polished) == len(relaxed) == 1 and not polished[0].converged and not relaxed[0].converged
    assert polished[0].residual_rel < relaxed[0].residual_rel  # the case under test
    level = ev.levels[-1].result
    assert level.status is Status.MAX_ITERATIONS
    assert level.residual_rel == pytest.approx(polished[0].residual_rel, rel=1e-12)
    np.testing.assert_array_equal(level.nodes, polished[0].nodes)
    assert "Newton from the coarser level's form stalled after 45 steps" in level.message
    assert level.newton_iterations == 45 + relaxed[0].newton_iterations
