"""Non-dominated sets (Pareto fronts) for two or three objectives. Pure numpy."""

from __future__ import annotations

import numpy as np

from core.types import FloatArray

__all__ = ["pareto_front"]


def pareto_front(values: FloatArray, maximize: list[bool]) -> np.ndarray:
    """Indices of the rows of ``values`` (n, k) that no other row dominates.

    A row dominates another when it is at least as good in every objective and better in one.
    """
    v = np.asarray(values, dtype=float).copy()
    if v.size == 0:
        return np.zeros(0, dtype=np.int64)
    for j, up in enumerate(maximize):
        if not up:
            v[:, j] = -v[:, j]
    order = np.lexsort(tuple(-v[:, j] for j in reversed(range(v.shape[1]))))
    if v.shape[1] == 2:
        # sorted by the first objective (best first, ties by the second): a row is on the front
        # when its second objective beats every row before it
        second = v[order, 1]
        best_before = np.maximum.accumulate(np.r_[-np.inf, second[:-1]])
        return np.sort(order[second > best_before])
    front: list[int] = []
    for i in order:
        row = v[i]
        dominated = False
        for f in front:
            other = v[f]
            if np.all(other >= row) and np.any(other > row):
                dominated = True
                break
        if not dominated and not any(np.array_equal(v[f], row) for f in front):
            front.append(int(i))
    return np.array(sorted(front), dtype=np.int64)
