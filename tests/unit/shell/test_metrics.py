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
