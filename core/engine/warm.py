"""Compile every kernel once, so that the first real solve does not pay for it.

Numba compiles each kernel on its first call and caches the machine code in a directory keyed by
the engine's source (:mod:`core.engine.jit`); a fresh install has no cache and its first form-finding
spends about 40 s compiling. :func:`warm_up` solves three tiny networks that between them call every
kernel with the argument types real networks use: a pinned net on the ground (relaxation, Newton's
tangent and energy, the stability check), two crossing struts with bending, a contact, non-linear cables
and a fold of the knit between them, and a square of knit triangles. ``make`` runs it after installing;
a worker runs it before its first claim.
"""

from __future__ import annotations

import time

import numpy as np

from core.engine.laws import make_fibre_laws, make_laws
from core.engine.network import build_network
from core.engine.solver import SolverOptions, solve

__all__ = ["warm_up"]


def warm_up() -> float:
    """Solve the three networks; returns the seconds it took (about 25 on a cold cache, under 0.1 warm)."""
    t0 = time.perf_counter()
    # a square of four pinned feet and a lifted centre under a load, on the ground
    nodes = [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0), (0, 0, 0.5)]
    fixed = np.zeros((5, 3), bool)
    fixed[:4] = True
    loads = np.zeros((5, 3))
    loads[4, 2] = -1.0
    net = build_network(nodes=nodes, edges=[(0, 4), (1, 4), (2, 4), (3, 4)], is_cable=False,
                        rest_length=1.6, ea=1e4, fixed=fixed, loads=loads, ground=True)
    solve(net, options=SolverOptions(max_seconds=120.0))
    # two crossing struts, bent at their middles and bearing on each other, held by four knit strips,
    # the knit folding across the first strut's line
    a, b = 0.45, 0.75
    x = [(-a, 0, 0), (0, 0, 0), (a, 0, 0), (0, -b, 0), (0, 0, 0), (0, b, 0)]
    edges = [(0, 1), (1, 2), (3, 4), (4, 5), (0, 3), (3, 2), (2, 5), (5, 0)]
    flat = float(np.hypot(a, b))
    index = np.r_[np.full((4, 2), -1), np.tile([0, -1], (4, 1))]
    scale = np.r_[np.zeros((4, 2)), np.tile([0.1, 0.0], (4, 1))]
    laws = make_laws([((0.0, 1.0, 2.0), (0.0, 100.0, 400.0))], index, scale)
    cross = build_network(nodes=x, edges=edges, is_cable=[False] * 4 + [True] * 4,
                          rest_length=[a, a, b, b] + [0.98 * flat] * 4, ea=[4.6e6] * 4 + [10.0] * 4, laws=laws,
                          hinges=[(0, 1, 2), (3, 4, 5)], hinge_ei=100.0, contacts=[(0, 1, 2, 3, 4, 5)],
                          contact_gap=0.014, folds=[(0, 2, 3, 5)], fold_stiffness=1e-3)
    solve(cross, options=SolverOptions(perturbation=(0.0, 0.0, 1e-3), max_seconds=120.0))
    # a square of knit triangles (wale, course and diagonal fibre families) pinned at three corners
    corners = np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])
    tri = np.array([(0, 1, 2), (0, 2, 3)])
    r2 = float(np.sqrt(0.5))
    fibres = np.array([(1.0, 0.0), (0.0, 1.0), (r2, r2), (r2, -r2)])
    pinned = np.zeros((4, 3), bool)
    pinned[:3] = True
    load = np.zeros((4, 3))
    load[3] = (-1.0, 1.0, -0.5)
    sheet = build_network(nodes=np.c_[corners * 1.1, np.zeros(4)], edges=np.zeros((0, 2)), is_cable=[], rest_length=[],
                          ea=[], fixed=pinned, loads=load, membranes=tri, membrane_rest=corners[tri],
                          membrane_directions=np.broadcast_to(fibres, (2, 4, 2)),
                          membrane_laws=make_fibre_laws([((0.0, 1.0, 2.0), (0.0, 100.0, 400.0)),
                                                         ((0.0, 1.0), (0.0, 20.0))]),
                          membrane_table=[(0, 0, 1, 1)] * 2, membrane_weight=np.ones((2, 4)))
    solve(sheet, options=SolverOptions(max_seconds=120.0))
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"compiled kernels ready in {warm_up():.1f} s")
