"""Score-card geometry against hand computations."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from core.shell.cable_net import CableNet
from core.shell.metrics import _sagging_edges

SQ3 = np.sqrt(3.0)


@pytest.mark.parametrize(("edge_force", "sag"), [(10.0, 1 / (8 * (10.0 / (20.0 * SQ3)))), (5.0, 0.5)])
def test_a_free_edge_sags_into_its_membrane_with_radius_force_over_tension(edge_force: float, sag: float) -> None:
    """Two equilateral triangles of side 1 (a rhombus), struts along the bottom and top, the
    diagonal shared, the two slanted sides free. The diagonal's tributary width is
    2 x cot(60 deg) / 2 = 1 / sqrt(3), so 20 N in it is t = 20 sqrt(3) N/m of knit; a free side
    carrying F sags as an arc of R = F / t, sagitta 1 / (8 R), at most half its length (5 N)."""
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, SQ3 / 2], [1.5, SQ3 / 2]])
    x = np.c_[xy, np.zeros(4)]
    net = CableNet(edges=np.array([[1, 2], [0, 2], [1, 3]]), rest_length=np.ones(3), ea=np.ones(3),
                   wale_angle=np.zeros(3), triangles=np.array([[0, 1, 2], [1, 3, 2]]), nodes=xy)
    forces = np.array([-30.0, -30.0, 20.0, edge_force, edge_force])
    drawn, members, sags = _sagging_edges(x, SimpleNamespace(ends=xy), net, forces, n_struts=2)
    np.testing.assert_allclose(sags, [sag, sag], rtol=1e-12)
    # the free side 0-2 bows towards node 1, the third corner of its triangle, by the sagitta at
    # its middle; the struts and the shared diagonal stay straight members
    inward = np.array([SQ3 / 2, -0.5, 0.0])
    middle = 0.5 * (x[0] + x[2]) + sag * inward
    assert np.min(np.linalg.norm(drawn[4:] - middle, axis=1)) < 1e-12
    straight = {tuple(sorted(m)) for m in members.tolist() if max(m) < 4}
    assert straight == {(0, 1), (2, 3), (1, 2)}
    assert len(members) == 3 + 2 * 8


def test_course_curvature_is_signed_convex_positive_concave_negative() -> None:
    """The pavilion's strut ends laid on a sphere of radius 4 m, outside (a dome) and inside (a bowl, its
    mirror image): the course-wise curvature across each petal is positive on the dome, negative in the
    bowl, and the same size."""
    from core.shell.metrics import _petal_curvatures
    from core.shell.pattern import strut_pattern
    from core.shell.presets import preset

    design = preset("pavilion-2019")
    pattern = strut_pattern(design)
    radius = 4.0
    r = np.linalg.norm(pattern.ends, axis=1)
    theta = r / radius
    edges = np.c_[np.arange(0, len(r), 2), np.arange(1, len(r), 2)]
    found = {}
    for side in (1.0, -1.0):
        x = np.c_[(radius * np.sin(theta) / r)[:, None] * pattern.ends,
                  side * radius * (np.cos(theta) - np.cos(theta.max()))]
        if side < 0:
            x[:, 2] += 2 * radius * (1 - np.cos(theta.max()))
        for p in range(3):
            feet = pattern.feet[pattern.end_petal[pattern.feet] == p]
            _, course = _petal_curvatures(x, pattern, p, x[feet].mean(axis=0), design.hub_radius, np.zeros(2), x,
                                          edges)
            assert course and np.sign(course[0]) == side
            found[(side, p)] = course[0]
    for p in range(3):
        assert found[(1.0, p)] == pytest.approx(-found[(-1.0, p)], rel=1e-9)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_a_side_view_of_a_circular_arc_gives_its_curvature(sign: float) -> None:
    """A shell of a circle's arc (radius 0.4 m, chord 0.3 m) with a knit 3 mm thick under its top line, seen
    across its axis: the chord-and-height curvature is 1/R exactly for a circle (8 h / (c^2 + 4 h^2) with
    h = R - sqrt(R^2 - c^2/4)), negative for the trough; the silhouette's slices cost it under 0.5 %."""
    from core.shell.metrics import side_view

    r, c = 0.4, 0.3
    t = np.linspace(-np.arcsin(c / 2 / r), np.arcsin(c / 2 / r), 401)
    s, z = r * np.sin(t), sign * (r * np.cos(t) - r)
    z -= z.min()  # on the table
    y = np.linspace(-0.05, 0.05, 11)
    pts = np.array([[si, yi, zi - d] for si, zi in zip(s, z, strict=True) for yi in y for d in (0.0, 0.003)])
    axis = np.array([np.cos(0.3), np.sin(0.3)])
    rot = np.array([[axis[0], -axis[1], 0.0], [axis[1], axis[0], 0.0], [0.0, 0.0, 1.0]])
    view = side_view(pts @ rot.T, axis)
    assert view.chord == pytest.approx(c, rel=1e-9) and np.sign(view.height) == sign
    assert view.curvature == pytest.approx(sign / r, rel=5e-3)
