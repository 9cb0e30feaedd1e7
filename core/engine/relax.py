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

The kernel returns plain arrays and a status code; :mod:`core.engine.solver` builds
the result. Codes: 0 converged, 1 iteration budget used, 2 diverged.
"""

from __future__ import annotations

import numpy as np

from core.engine.contact import gap_gradient
from core.engine.folds import FOLD_MASS_FACTOR, fold_gradient
from core.engine.jit import njit
from core.engine.laws import law_arrays
from core.engine.network import Network
from core.types import FloatNx3

__all__ = ["relax", "starts_slack", "RELAX_CONVERGED", "RELAX_BUDGET", "RELAX_DIVERGED"]

RELAX_CONVERGED = 0
RELAX_BUDGET = 1
RELAX_DIVERGED = 2

MASS_SAFETY = 1.0
"""Factor on the Gershgorin mass bound (dimensionless, >= 1 keeps the scheme stable)."""


@njit(nogil=True, inline="always", error_model="numpy")
def law_force(k, length, rest, cable, idx, scl, ls, lf, ln):  # pragma: no cover - compiled
    """(force N, tangent dT/dL N/m) of law member k (``idx[k, 0] >= 0``) at ``length``:
    :func:`law_state` without the energy, for the relaxation. The caller handles linear members
    itself: with the energy, or with the linear branch in here, each step took 5x as long."""
    l0 = rest[k]
    eps = (length - l0) / l0
    t = 0.0
    kt = 0.0
    for term in range(2):
        q = idx[k, term]
        if q < 0:
            continue
        n = ln[q]
        seg = 0
        if eps >= ls[q, n - 1]:
            seg = n - 2
        else:
            while seg < n - 2 and eps >= ls[q, seg + 1]:
                seg += 1
        slope = (lf[q, seg + 1] - lf[q, seg]) / (ls[q, seg + 1] - ls[q, seg])
        s = scl[k, term]
        t += s * (lf[q, seg] + slope * (eps - ls[q, seg]))
        kt += s * slope / l0  # the same arithmetic as law_state's: the same numbers
    if cable[k] and t < 0.0:
        t = 0.0
    return t, kt


@njit(nogil=True, inline="always", error_model="numpy")
def _hinge_step(x, hi, hk, r, s):  # pragma: no cover - compiled
    """The bent struts' forces into ``r`` and their stiffness bounds into ``s``: the compiled twin of
    :func:`core.engine.bending.hinge_forces`. The bound ``6 k (1/|u| + 1/|v|)^2`` on every axis of
    the three nodes is at least the Gershgorin row sum of the hinge's tangent (checked in the tests)."""
    for h in range(hi.shape[0]):
        ia = hi[h, 0]
        ib = hi[h, 1]
        ic = hi[h, 2]
        u0 = x[ib, 0] - x[ia, 0]
        u1 = x[ib, 1] - x[ia, 1]
        u2 = x[ib, 2] - x[ia, 2]
        v0 = x[ic, 0] - x[ib, 0]
        v1 = x[ic, 1] - x[ib, 1]
        v2 = x[ic, 2] - x[ib, 2]
        a = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        b = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        if a <= 0.0 or b <= 0.0:
            continue
        iab = 1.0 / (a * b)
        c = (u0 * v0 + u1 * v1 + u2 * v2) * iab
        ca = c / (a * a)
        cb = c / (b * b)
        k = hk[h]
        gu0 = v0 * iab - ca * u0
        gu1 = v1 * iab - ca * u1
        gu2 = v2 * iab - ca * u2
        gv0 = u0 * iab - cb * v0
        gv1 = u1 * iab - cb * v1
        gv2 = u2 * iab - cb * v2
        r[ia, 0] -= k * gu0
        r[ia, 1] -= k * gu1
        r[ia, 2] -= k * gu2
        r[ib, 0] += k * (gu0 - gv0)
        r[ib, 1] += k * (gu1 - gv1)
        r[ib, 2] += k * (gu2 - gv2)
        r[ic, 0] += k * gv0
        r[ic, 1] += k * gv1
        r[ic, 2] += k * gv2
        w = 1.0 / a + 1.0 / b
        bound = 6.0 * k * w * w
        for p in range(3):
            s[ia, p] += bound
            s[ib, p] += bound
            s[ic, p] += bound


CONTACT_TOUCH = 1e-9
"""A contact counts as touching (its reaction is taken) while its gap is below this share of d."""


@njit(nogil=True, error_model="numpy")
def _mass_floor(s):  # pragma: no cover - compiled
    """The relaxation's smallest mass, as its integration step sets it."""
    smax = 0.0
    for a in range(s.shape[0]):
        for c in range(3):
            if s[a, c] > smax:
                smax = s[a, c]
    return 1e-9 * smax if smax > 0.0 else 1.0


@njit(nogil=True, error_model="numpy")
def _contact_masses(x, s, free, ground, ci, q, mfloor, minv):  # pragma: no cover - compiled
    """The inverse masses (6, 3) of contact row ``q``'s nodes, 0 on held dofs: supported ones, and
    the vertical of a node on the ground (the ground holds it there; without this a crossing resting
    on the floor shared its reaction between the floor and the strut above, and the two took turns:
    measured, the relaxation of the 1:20 study on a table stalled at a relative residual of 1e-2)."""
    for k in range(6):
        node = ci[q, k]
        for p in range(3):
            ma = 0.5 * MASS_SAFETY * s[node, p]
            held = not free[node, p] or (ground and p == 2 and x[node, 2] <= 0.0)
            minv[k, p] = 0.0 if held else 1.0 / (ma if ma > mfloor else mfloor)


@njit(nogil=True, error_model="numpy")
def _contact_step(x, v, r, s, free, ground, ci, cd, cs, project):  # noqa: C901  # pragma: no cover - compiled
    """Crossing struts in the relaxation (:mod:`core.engine.contact`), held like the ground.

    ``project`` False: a touching contact's reaction ``lambda grad g`` is added to ``r``, with
    ``lambda >= 0`` the least that keeps the next velocity step from pushing the pair together
    (mass-weighted). True: an overlapping pair is moved apart along ``M^-1 grad g`` by one
    linearized step onto g = 0, and its approach velocity is removed."""
    grad = np.empty((6, 3))
    minv = np.empty((6, 3))
    mfloor = -1.0
    for q in range(ci.shape[0]):
        g = gap_gradient(x, ci, q, cd[q], cs[q], grad)
        if not np.isfinite(g) or g >= CONTACT_TOUCH * abs(cd[q]):
            continue
        if mfloor < 0.0:
            mfloor = _mass_floor(s)
        _contact_masses(x, s, free, ground, ci, q, mfloor, minv)
        gmg = 0.0
        push = 0.0
        vel = 0.0
        for k in range(6):
            node = ci[q, k]
            for p in range(3):
                gmg += grad[k, p] * grad[k, p] * minv[k, p]
                push += grad[k, p] * minv[k, p] * r[node, p]
                vel += grad[k, p] * v[node, p]
        if gmg <= 0.0:
            continue
        if not project:
            lam = -push / gmg
            if lam > 0.0:
                for k in range(6):
                    node = ci[q, k]
                    for p in range(3):
                        r[node, p] += lam * grad[k, p]
            continue
        if g < 0.0:
            step = -g / gmg
            back = vel / gmg if vel < 0.0 else 0.0
            for k in range(6):
                node = ci[q, k]
                for p in range(3):
                    x[node, p] += step * minv[k, p] * grad[k, p]
                    v[node, p] -= back * minv[k, p] * grad[k, p]


@njit(nogil=True, inline="always", error_model="numpy")
def _fold_step(x, fi, fk, r, s):  # pragma: no cover - compiled
    """The folds' forces into ``r`` and their stiffness bounds into ``s`` (the compiled twin of
    :func:`core.engine.folds.fold_forces`)."""
    grad = np.empty((4, 3))
    for q in range(fi.shape[0]):
        _, w = fold_gradient(x, fi, q, grad)
        k = fk[q]
        bound = FOLD_MASS_FACTOR * k * w * w
        for a in range(4):
            node = fi[q, a]
            for p in range(3):
                r[node, p] += k * grad[a, p]
                s[node, p] += bound


@njit(nogil=True, error_model="numpy")  # no zero-division checks: 14x faster laws
def _relax_kernel(  # noqa: C901, PLR0915 - a compiled kernel, one loop
    x, v, ke_prev, ei, ej, rest, ea, cable, idx, scl, ls, lf, le, ln, free, loads, ground, tol_rel, max_iter,
    limit, x0, floor, slack_start, hi, hk, ci, cd, cs, fi, fk
):  # pragma: no cover - compiled
    n = x.shape[0]
    m = ei.shape[0]
    linear_only = idx.shape[0] == 0
    r = np.empty((n, 3))
    s = np.empty((n, 3))
    res = 0.0
    tmax = 0.0
    fmax = floor
    for a in range(n):
        for c in range(3):
            fa = abs(loads[a, c])
            if fa > fmax:
                fmax = fa
    it = 0
    code = 1
    while True:
        # forces and nodal stiffness sums at the current positions
        for a in range(n):
            for c in range(3):
                s[a, c] = 0.0
                r[a, c] = loads[a, c]
        tmax = 0.0
        for k in range(m):
            i = ei[k]
            j = ej[k]
            dx = x[j, 0] - x[i, 0]
            dy = x[j, 1] - x[i, 1]
            dz = x[j, 2] - x[i, 2]
            length = np.sqrt(dx * dx + dy * dy + dz * dz)
            # a slack member's tangent stays in the mass, so a node held only by slack
            # cables moves no faster than when they are taut
            if linear_only or idx[k, 0] < 0:
                kax = ea[k] / rest[k]
                t = kax * (length - rest[k])
                if cable[k] and t < 0.0:
                    t = 0.0
            else:
                t, kax = law_force(k, length, rest, cable, idx, scl, ls, lf, ln)
            at = abs(t)
            if at > tmax:
                tmax = at
            if length > 0.0:
                inv = 1.0 / length  # one division; the rest are products
                q = t * inv
                ux = abs(dx) * inv
                uy = abs(dy) * inv
                uz = abs(dz) * inv
            else:
                q = 0.0
                ux = uy = uz = 1.0
            if slack_start and cable[k] and t <= 0.0:
                # a net that starts all slack: a slack cable takes up its slack in a direction not
                # known yet, so its stiffness bounds every axis (it steps no faster than when taut)
                sx = sy = sz = kax
            else:
                # Gershgorin row sums of |(EA/L0 - T/L) b b^T + (T/L) I|, per axis
                coef = abs(kax - q) * (ux + uy + uz)
                aq = abs(q)
                sx = coef * ux + aq
                sy = coef * uy + aq
                sz = coef * uz + aq
            s[i, 0] += sx
            s[i, 1] += sy
            s[i, 2] += sz
            s[j, 0] += sx
            s[j, 1] += sy
            s[j, 2] += sz
            r[i, 0] += q * dx
            r[i, 1] += q * dy
            r[i, 2] += q * dz
            r[j, 0] -= q * dx
            r[j, 1] -= q * dy
            r[j, 2] -= q * dz
        if hi.shape[0]:
            _hinge_step(x, hi, hk, r, s)
        if fi.shape[0]:
            _fold_step(x, fi, fk, r, s)
        if ci.shape[0]:
            _contact_step(x, v, r, s, free, ground, ci, cd, cs, False)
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
        if res <= tol_rel * scale and ke_prev[0] >= 0.0:
            code = 0
            break
        if it >= max_iter:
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
        if ci.shape[0]:
            _contact_step(x, v, r, s, free, ground, ci, cd, cs, True)
        if it % 64 == 0:
            for a in range(n):
                for c in range(3):
                    xv = x[a, c]
                    if not np.isfinite(xv) or abs(xv - x0[a, c]) > limit:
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
        self.members: tuple[np.ndarray, ...] | None = None


def member_arrays(net: Network) -> tuple[np.ndarray, ...]:
    """(ends i, ends j, rest length, EA, cable, the six law arrays) with the members sorted by their
    end nodes: the kernel then walks the node arrays nearly in order (1.6x faster steps at 18,000
    nodes)."""
    ei, ej = net.edges[:, 0], net.edges[:, 1]
    order = np.lexsort((np.maximum(ei, ej), np.minimum(ei, ej)))
    idx, scl, *tables = law_arrays(net.laws)
    if len(idx):
        idx, scl = np.ascontiguousarray(idx[order]), np.ascontiguousarray(scl[order])
    per_member = tuple(np.ascontiguousarray(a[order]) for a in (ei, ej, net.rest_length, net.ea, net.is_cable))
    return (*per_member, idx, scl, *tables)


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
        state.members = member_arrays(net)
    it, code, res, tmax = _relax_kernel(  # type: ignore[call-arg]
        state.x,
        state.v,
        state.ke,
        *state.members,
        net.free,
        net.loads,
        net.ground,
        float(tol_rel),
        int(max_iter),
        float(limit),
        state.x0,
        net.force_floor(),
        bool(slack_start),
        net.hinges,
        net.hinge_stiffness,
        net.contacts,
        net.contact_gap,
        net.contact_sign,
        net.folds,
        net.fold_stiffness,
    )
    return int(it), int(code), float(res), float(tmax)
