"""The signless quadric measure of a piece's curl the 1:20 study used first (tests/unit/shell/test_study_on_table.py,
benchmarks.insertion_order): written here, apart from the code under test."""

from __future__ import annotations

import numpy as np


def quadric_arcs(ends: np.ndarray) -> tuple[float, float]:
    """Arc curvatures (1/m) along x (wale-wise) and y (course-wise): a quadric fitted to the strut ends, its
    sagitta h over the ends' extent c along the axis, then the paper's circle through chord and height,
    8 h / (c^2 + 4 h^2)."""
    x, y, z = ends.T
    a = np.c_[np.ones_like(x), x, y, x * x / 2, y * y / 2, x * y]
    k = np.linalg.lstsq(a, z, rcond=None)[0]
    out = []
    for kk, c in ((k[3], np.ptp(x)), (k[4], np.ptp(y))):
        h = abs(kk) * c * c / 8
        out.append(8 * h / (c * c + 4 * h * h))
    return out[0], out[1]
