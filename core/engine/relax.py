"""Kinetic-damping dynamic relaxation (Barnes 1999), compiled with numba.

The kernel integrates fictitious masses with unit time step and resets the
velocities at every kinetic-energy peak. Each degree of freedom has its own
mass, the Gershgorin bound that keeps the explicit scheme stable:
``m_ia = (dt^2 / 2) * sum over members of the row sum of |K_e|`` for axis a,
with ``K_e = (EA/L0) b b^T + (T/L)(I - b b^T)`` bounded using |T| (so a
compressed strut raises the mass rather than lowering it). Per-axis masses
let a node move freely across a stiff strut while staying stable along it,
which is what a strut-in-membrane network with stiffness ratios of 1e3 and
more needs. Masses are recomputed every step.

The kernel assembles the elements' forces and bounds (:mod:`core.engine.elements`: each one line
below), returns plain arrays and a status code; :mod:`core.engine.solver` builds the result. Codes:
0 converged, 1 iteration budget used, 2 diverged.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.elements import contacts, folds, hinges, members, membranes
from core.engine.elements.common import MASS_SAFETY
from core.engine.jit import njit
from core.engine.network import Network
from core.types import FloatNx3

__all__ = ["relax", "starts_slack", "RELAX_CONVERGED", "RELAX_BUDGET", "RELAX_DIVERGED"]

RELAX_CONVERGED = 0
RELAX_BUDGET = 1
RELAX_DIVERGED = 2


class Budget(NamedTuple):
    """When the relaxation stops: converged (``tol_rel``), out of steps (``max_iter``), diverged
    (a node farther than ``limit`` m from ``x0``)."""

    tol_rel: float
    max_iter: int
    limit: float
    floor: float
    """The smallest force scale of the relative residual, N."""


@njit(nogil=True, error_model="numpy")  # no zero-division checks: 14x faster laws
def _relax_kernel(  # noqa: C901, PLR0915 - a compiled kernel, one loop
    x, v, ke_prev, x0, mem, hin, con, fol, mbr, free, loads, ground, budget, slack_start
):  # pragma: no cover - compiled
    n = x.shape[0]
    r = np.empty((n, 3))
    s = np.empty((n, 3))
    res = 0.0
    tmax = 0.0
    fmax = budget.floor
    for a in range(n):
        for c in range(3):
            fa = abs(loads[a, c])
            if fa > fmax:
                fmax = fa
    it = 0
    code = 1
    while True:
        # forces and nodal stiffness sums at the current positions, element by element
        for a in range(n):
            for c in range(3):
                s[a, c] = 0.0
                r[a, c] = loads[a, c]
        tmax = members.relax_forces(x, mem, r, s, slack_start)
        if hin.nodes.shape[0]:
            hinges.relax_forces(x, hin, r, s)
        if fol.nodes.shape[0]:
            folds.relax_forces(x, fol, r, s)
        if mbr.nodes.shape[0]:
            fm = membranes.relax_forces(x, mbr, r, s, slack_start)
            if fm > tmax:
                tmax = fm
        if con.nodes.shape[0]:  # the stuck contacts' springs, then the reactions last: they hold what the forces push
            contacts.relax_forces(x, con, r, s)
            contacts.relax_react(x, v, r, s, free, ground, con, False)
        # residual over free, unsupported directions (ground reactions excluded)
        res = 0.0
        smax = 0.0
        for a in range(n):
            for c in range(3):
                if s[a, c] > smax:
                    smax = s[a, c]
            for c in range(3):
                if not free[a, c]:
                    continue
                ra = r[a, c]
                if c == 2 and ground and x[a, 2] <= 0.0 and ra < 0.0:
                    continue
                if not np.isfinite(ra):
                    return it, 2, np.inf, tmax
                if abs(ra) > res:
                    res = abs(ra)
        scale = tmax if tmax > fmax else fmax
        if res <= budget.tol_rel * scale and ke_prev[0] >= 0.0:
            code = 0
            break
        if it >= budget.max_iter:
            code = 1
            break
        it += 1
        # integrate: v(t+1/2) = v(t-1/2) + R/m (half step right after a reset)
        mfloor = 1e-9 * smax if smax > 0.0 else 1.0
        ke = 0.0
        momentum = ke_prev[0] < 0.0  # first step with a given initial velocity
        half = 0.5 if ke_prev[0] == 0.0 else 1.0
        for a in range(n):
            for c in range(3):
                ma = 0.5 * MASS_SAFETY * s[a, c]
                if ma < mfloor:
                    ma = mfloor
                if free[a, c]:
                    v[a, c] += half * r[a, c] / ma
                    ke += ma * v[a, c] * v[a, c]
        if ke < ke_prev[0] and not momentum:
            # energy peak passed: step back to it (x* = x(t) - v(t-1/2)/2) and stop
            for a in range(n):
                for c in range(3):
                    ma = 0.5 * MASS_SAFETY * s[a, c]
                    if ma < mfloor:
                        ma = mfloor
                    if free[a, c]:
                        vprev = v[a, c] - r[a, c] / ma
                        x[a, c] -= 0.5 * vprev
                        v[a, c] = 0.0
            ke_prev[0] = 0.0
        else:
            ke_prev[0] = ke
            for a in range(n):
                for c in range(3):
                    if free[a, c]:
                        x[a, c] += v[a, c]
        if ground:
            for a in range(n):
                if free[a, 2] and x[a, 2] < 0.0:
                    x[a, 2] = 0.0
                    if v[a, 2] < 0.0:
                        v[a, 2] = 0.0
        if con.nodes.shape[0]:
            contacts.relax_react(x, v, r, s, free, ground, con, True)
        if it % 64 == 0:
            for a in range(n):
                for c in range(3):
                    xv = x[a, c]
                    if not np.isfinite(xv) or abs(xv - x0[a, c]) > budget.limit:
                        return it, 2, res, tmax
    return it, code, res, tmax


class RelaxState:
    """Positions and velocities carried between chunks of relaxation."""

    def __init__(self, x: FloatNx3, v: FloatNx3 | None = None) -> None:
        self.x = np.ascontiguousarray(x, dtype=np.float64).copy()
        self.v = np.zeros_like(self.x) if v is None else np.array(v, dtype=np.float64)
        self.ke = np.zeros(1)
        if v is not None:
            self.ke[0] = -1.0  # keep the given momentum through the first step
        self.x0 = self.x.copy()
        self.members: members.Members | None = None


def starts_slack(net: Network, x: FloatNx3) -> bool:
    """Every cable shorter than its rest length at ``x`` (a chain drawn straight, a net drawn flat)."""
    cables = net.is_cable
    if not cables.any():
        return False
    d = x[net.edges[cables, 1]] - x[net.edges[cables, 0]]
    return bool(np.all(np.linalg.norm(d, axis=1) < net.rest_length[cables] * (1 - 1e-9)))


def relax(
    net: Network, state: RelaxState, *, tol_rel: float, max_iter: int, limit: float, slack_start: bool = False
) -> tuple[int, int, float, float]:
    """Run at most ``max_iter`` steps; returns (iterations, code, residual_abs, max_abs_force).
    ``slack_start``: the net started with every cable slack (:func:`starts_slack`): slack cables
    then bound the masses of every axis."""
    if state.members is None:
        state.members = members.bundle(net, by_nodes=True)
    it, code, res, tmax = _relax_kernel(  # type: ignore[call-arg]
        state.x, state.v, state.ke, state.x0, state.members, hinges.bundle(net), contacts.bundle(net),
        folds.bundle(net), membranes.bundle(net), net.free, net.loads, net.ground,
        Budget(float(tol_rel), int(max_iter), float(limit), net.force_floor()), bool(slack_start))
    return int(it), int(code), float(res), float(tmax)
