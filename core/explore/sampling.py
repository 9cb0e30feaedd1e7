"""Design-space sampling for sweeps: grid, random, Latin hypercube, Sobol (scipy.stats.qmc).

Pure: parameter ranges in, points out; the same seed gives the same points.

Sobol' points are the first ``n`` of a scrambled sequence (Owen scrambling, seeded). Its balance properties
hold for the first 2^m points; any other ``n`` is that sequence's prefix, as good a fill as its size allows,
and no warning is raised for it (scipy warns once per call: the sweep sizes are the user's to choose).
"""

from __future__ import annotations

import math
import warnings
from typing import Literal

import numpy as np
from scipy.stats import qmc

__all__ = ["Method", "sample"]

Method = Literal["grid", "random", "lhs", "sobol"]


def sample(vary: dict[str, tuple[float, float]], *, method: Method, n: int, seed: int,
           integer: frozenset[str] = frozenset()) -> list[dict[str, float]]:
    """``n`` points (for ``grid``: the largest full grid with at most ``n`` points)."""
    names = list(vary)
    lo = np.array([vary[k][0] for k in names], dtype=float)
    hi = np.array([vary[k][1] for k in names], dtype=float)
    d = len(names)
    if method == "grid":
        per = max(1, int(math.floor(n ** (1.0 / d) + 1e-9)))
        axes = [np.linspace(0.0, 1.0, per) if per > 1 else np.array([0.5]) for _ in range(d)]
        unit = np.array(np.meshgrid(*axes, indexing="ij")).reshape(d, -1).T
    elif method == "random":
        unit = np.random.default_rng(seed).random((n, d))
    elif method == "lhs":
        unit = qmc.LatinHypercube(d=d, seed=seed).random(n)
    elif method == "sobol":
        with warnings.catch_warnings():  # a prefix of the sequence, documented above
            warnings.filterwarnings("ignore", message="The balance properties of Sobol' points require",
                                    category=UserWarning)
            unit = qmc.Sobol(d=d, scramble=True, seed=seed).random(n)
    else:
        raise ValueError(f"method must be grid, random, lhs or sobol, got {method!r}")
    points = lo + unit * (hi - lo)
    out = []
    for p in points:
        point = {}
        for k, v in zip(names, p, strict=True):
            point[k] = int(round(v)) if k in integer else float(v)
        out.append(point)
    return out
