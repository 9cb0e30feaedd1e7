"""Pareto fronts against brute force on hand-made and random points."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from core.explore.pareto import pareto_front


def test_hand_made_front() -> None:
    pts = np.array([[1, 5], [2, 4], [3, 3], [2, 2], [0, 6], [3, 1]], dtype=float)
    assert pareto_front(pts, [True, True]).tolist() == [0, 1, 2, 4]
    assert pareto_front(pts, [False, False]).tolist() == [0, 3, 4, 5]
    assert pareto_front(pts, [True, False]).tolist() == [5]  # (3, 1) beats (3, 3) on the second


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.integers(1, 40), st.integers(2, 3), st.integers(0, 10_000))
def test_matches_brute_force(n: int, k: int, seed: int) -> None:
    v = np.random.default_rng(seed).integers(0, 6, size=(n, k)).astype(float)
    front = pareto_front(v, [True] * k).tolist()

    def dominated(i: int) -> bool:
        return any(np.all(v[j] >= v[i]) and np.any(v[j] > v[i]) for j in range(n))

    assert all(not dominated(i) for i in front)
    assert len({tuple(v[i]) for i in front}) == len(front)  # equal rows listed once
    assert {tuple(v[i]) for i in range(n) if not dominated(i)} == {tuple(v[i]) for i in front}
