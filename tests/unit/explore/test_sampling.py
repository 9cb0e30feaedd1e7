"""Sweep sampling: the same seed gives the same points, in the ranges; Sobol' sizes that are not powers of two
are the sequence's prefix, without scipy's warning; scipy's own balance holds at a power of two."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.stats import qmc

from core.explore.sampling import sample

VARY = {"wale_stretch": (1.9, 2.3), "footprint_contraction": (0.5, 0.7)}


@pytest.mark.parametrize("method", ["random", "lhs", "sobol"])
def test_points_are_seeded_and_in_range(method: str) -> None:
    a = sample(VARY, method=method, n=37, seed=3)  # type: ignore[arg-type]
    assert a == sample(VARY, method=method, n=37, seed=3)  # type: ignore[arg-type]
    assert a != sample(VARY, method=method, n=37, seed=4)  # type: ignore[arg-type]
    for k, (lo, hi) in VARY.items():
        assert all(lo <= p[k] <= hi for p in a)


def test_sobol_of_any_size_is_the_sequences_prefix_without_a_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        prefix = sample(VARY, method="sobol", n=200, seed=1)
    full = sample(VARY, method="sobol", n=256, seed=1)
    assert prefix == full[:200]
    # at a power of two the scrambled net's discrepancy is scipy's own (and below a random draw's)
    unit = np.array([[(p[k] - lo) / (hi - lo) for k, (lo, hi) in VARY.items()] for p in full])
    rand = np.random.default_rng(1).random((256, 2))
    assert qmc.discrepancy(unit) < qmc.discrepancy(rand)
