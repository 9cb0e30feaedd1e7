"""Independent equilibrium check: recomputes forces from positions with plain numpy loops.

Shares no code with ``core``: member force = EA (L - L0) / L0, zero for a slack cable;
nodal balance over free coordinates, ground reactions (node on z = 0 pushed down) excluded.
"""

from __future__ import annotations

import numpy as np


def imbalance(nodes, edges, is_cable, rest, ea, fixed, loads, ground=False) -> tuple[float, float]:
    """(largest free-coordinate imbalance N, largest member force N)."""
    x = np.asarray(nodes, float)
    r = np.array(loads, float, copy=True)
    tmax = 0.0
    for (i, j), c, l0, k in zip(edges, is_cable, rest, ea, strict=True):
        d = x[j] - x[i]
        length = float(np.sqrt(d @ d))
        t = k * (length - l0) / l0
        if c and t < 0:
            t = 0.0
        tmax = max(tmax, abs(t))
        r[i] += t * d / length
        r[j] -= t * d / length
    worst = 0.0
    size = float(np.ptp(x, axis=0).max()) or 1.0
    for a in range(x.shape[0]):
        for c in range(3):
            if fixed[a][c]:
                continue
            if ground and c == 2 and x[a, 2] <= 1e-9 * size and r[a, 2] <= 0:
                continue
            worst = max(worst, abs(r[a, c]))
    return worst, tmax


def assert_equilibrium(net, result, tol: float) -> None:
    """The returned positions balance to ``tol`` relative to the largest member force."""
    worst, tmax = imbalance(net.nodes * 0 + result.nodes, net.edges, net.is_cable, net.rest_length,
                            net.ea, net.fixed, net.loads, net.ground)
    # force scale: the largest member force or load, and at least the force of a 1e-6 strain in
    # the softest member (the documented floor of the relative residual)
    scale = max(tmax, float(np.abs(net.loads).max(initial=0.0)), 1e-6 * float(np.min(net.ea)))
    # the force EA (L - L0) / L0 cannot be computed closer than ~eps EA L / L0 (cancellation in
    # L - L0), and two codes summing in different orders differ by that much
    stretch = np.maximum(result.lengths, net.rest_length) / net.rest_length
    roundoff = 64 * np.finfo(float).eps * float(np.max(net.ea * stretch))
    assert worst <= tol * scale * 1.01 + roundoff, f"imbalance {worst:.3e} N vs {tol:.1e} x {scale:.3e} N"
    if net.ground:
        free_z = ~net.fixed[:, 2]
        assert np.all(result.nodes[free_z, 2] >= 0.0)
