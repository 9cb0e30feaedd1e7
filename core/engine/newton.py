"""Newton polish: damped tangent-stiffness steps on the total potential energy.

Starts from a point dynamic relaxation brought near equilibrium. Each step
solves ``(K + mu diag|K|) dx = R``: with ``mu = 0`` it is Newton's method
(quadratic convergence near a stable equilibrium); where the tangent is
indefinite or the step would not lower the energy, ``mu`` grows and the step
turns toward a scaled relaxation step (Levenberg-Marquardt damping). Along each
direction a backtracking line search (quadratic interpolation of the energy)
looks for a point that lowers the potential energy enough (Armijo) or halves
the residual before damping is raised.

Active sets: slack cables drop out of the tangent (zero stiffness and force
while shorter than their rest length); free nodes on the ground plane with a
downward residual are held at z = 0 and released when pulled up. Rigid-body
modes that no support removes are closed with Lagrange multipliers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from core.engine.linsolve import Factor, SymmetricSolver, solve_bordered, zero_energy_modes
from core.engine.mechanics import unconstrained_modes
from core.engine.network import Network
from core.engine.tangent import Assembler, active_mask, energy_state
from core.types import FloatNx3

__all__ = ["NewtonExit", "NewtonOutcome", "newton_polish"]

# step control ---------------------------------------------------------------------------------
STEP_CAP = 0.5
"""Largest nodal move of one step, in units of the median rest length (of a membrane's edge, for a network of
membranes alone)."""
LINE_SEARCH_STEPS = 6
"""Backtracking trials along one Newton direction before the step is damped instead."""
ARMIJO = 1e-4
"""Sufficient decrease: a step is accepted when the energy drops by this fraction of the slope's promise."""
RESIDUAL_CUT = 0.5
"""...or when it cuts the absolute residual below this fraction."""
BACKTRACK_BOUNDS = (0.1, 0.5)
"""Each backtrack shrinks the step length to between these fractions of the last trial."""
NONFINITE_BACKTRACK = 0.1
"""Step length factor after a trial whose energy is not finite."""
# Levenberg-Marquardt damping ---------------------------------------------------------------------
MU_START = 1e-6
"""Damping factor of the first damped step (dimensionless, on diag|K|)."""
MU_GROW = 10.0
"""Damping grows by this factor after each step that could not be accepted."""
MU_SHRINK = 0.1
"""...and shrinks by this factor after an accepted one,"""
MU_OFF = 1e-9
"""...down to plain Newton (0) once below this."""
MU_MAX = 1e8
"""Largest damping factor before a polish is given up (dimensionless)."""
SINGULAR_FLOOR = 1e-12
"""Added to the tangent's diagonal on every step, times its largest entry (N/m). A membrane refined
past its taut parts has nodes joined only by slack knit (no stiffness, no force: weightless, they may
sit anywhere); without a floor the tangent is singular there and the step, mostly motion of those
nodes, is capped to nothing and Newton stalls. With it those nodes stay put and the rest converges."""
# chord steps ------------------------------------------------------------------------------------
CHORD_FROM = 1e-2
"""After a plain Newton step that cut the relative residual below this fraction of the last, the steps go on with
that step's factorization (the chord method: a solve instead of an assembly and a factorization) ..."""
CHORD_CUT = 0.1
"""...as long as each cuts it below this fraction of the last; past that, Newton again. In Newton's quadratic range
a chord step converges at the rate |K0^-1 (K - K0)|, about the last step's relative length (Ortega and Rheinboldt,
*Iterative Solution of Nonlinear Equations in Several Variables*, sec. 10.2)."""


class NewtonExit(StrEnum):
    """How a polish ended (the value is the message)."""

    CONVERGED = "converged"
    TOO_FAR = "Newton steps needed damping: too far out"
    NO_DESCENT = "no step lowers the energy or the residual"
    BUDGET = "Newton iteration budget used"
    TIME = "the time limit came first"


@dataclass(frozen=True)
class NewtonOutcome:
    x: FloatNx3
    converged: bool
    iterations: int
    residual_abs: float
    residual_rel: float
    reason: NewtonExit
    energy_drop: float = 0.0
    """Potential energy the accepted steps released, J (>= 0)."""
    factor: Factor | None = None
    """The tangent's structure and LDL^T solver as last used, for a stability check to reuse."""


@dataclass
class _Iterate:
    """The current point and its residual state."""

    x: FloatNx3
    res: float
    rel: float
    r: FloatNx3
    energy: float


@dataclass(frozen=True)
class _Linearization:
    """The tangent at one iterate over its active dofs."""

    act: np.ndarray
    asm: Assembler
    data: np.ndarray
    rhs: np.ndarray
    border: np.ndarray | None
    d0: np.ndarray
    diag: np.ndarray
    scale: float
    """The largest |diagonal entry|, N/m."""


def _linearize(net: Network, it: _Iterate, asm: Assembler | None, rigid_free: bool) -> _Linearization:
    """Assemble the tangent at ``it`` (reusing ``asm`` while the active set holds)."""
    act = active_mask(net, it.x, it.r).reshape(-1)
    dof = np.full(act.size, -1, dtype=np.int64)
    dof[act] = np.arange(int(act.sum()))
    if asm is None or asm.key != dof.tobytes():
        asm = Assembler(net, dof)
    _, _, data = asm.upper(it.x)
    border = zero_energy_modes(asm.full(data), unconstrained_modes(net, it.x)[act]) if rigid_free else None
    d0 = data[asm.diag_pos]
    diag = np.abs(d0)
    scale = max(float(diag.max(initial=0.0)), 1.0)
    diag = np.where(diag > 0.0, diag, scale)
    return _Linearization(act, asm, data, it.r.reshape(-1)[act], border, d0, diag, scale)


def _direction(lin: _Linearization, linear: SymmetricSolver, mu: float, cap: float
               ) -> tuple[FloatNx3, float] | None:
    """The damped Newton step (capped at ``cap``) and the energy's slope along it, or None when
    the step is singular or not a descent direction."""
    asm, data = lin.asm, lin.data.copy()
    data[asm.diag_pos] = lin.d0 + mu * lin.diag + SINGULAR_FLOOR * lin.scale
    if lin.border is not None:
        step = solve_bordered(asm.full(data), lin.rhs, lin.border)
    else:
        step = linear.solve(asm.matrix(data), lin.rhs, asm.key, asm)
    if step is None or float(step @ lin.rhs) <= 0.0:
        return None
    longest = float(np.max(np.abs(step)))
    if longest > cap:
        step *= cap / longest
    full = np.zeros(lin.act.size)
    full[lin.act] = step
    return full.reshape(-1, 3), -float(step @ lin.rhs)  # dE/d(alpha) at 0 (the residual is -grad E)


def _line_search(net: Network, it: _Iterate, direction: FloatNx3, slope: float, tol_rel: float) -> _Iterate | None:
    """Backtrack along ``direction`` to a point that lowers the energy enough (Armijo), cuts the
    residual or converges; None when no trial does."""
    alpha = 1.0
    lo, hi = BACKTRACK_BOUNDS
    for _ in range(LINE_SEARCH_STEPS):
        trial = it.x + alpha * direction
        if net.ground:
            below = net.free[:, 2] & (trial[:, 2] < 0.0)
            trial[below, 2] = 0.0
        res, rel, r, energy = energy_state(net, trial)
        if not np.isfinite(energy):
            alpha *= NONFINITE_BACKTRACK
            continue
        if energy <= it.energy + ARMIJO * alpha * slope or res < RESIDUAL_CUT * it.res or rel <= tol_rel:
            return _Iterate(trial, res, rel, r, energy)
        # minimum of the quadratic through E(0), E'(0) and E(alpha), kept in [lo, hi] alpha
        curv = energy - it.energy - slope * alpha
        guess = -slope * alpha * alpha / (2.0 * curv) if curv > 0.0 else hi * alpha
        alpha = min(max(guess, lo * alpha), hi * alpha)
    return None


def _chord(net: Network, it: _Iterate, lin: _Linearization, linear: SymmetricSolver, tol_rel: float) -> _Iterate:
    """Chord steps from ``it`` with the factorization of ``lin`` (the last Newton step's, undamped), while the
    active set is that one's and each step cuts the relative residual by :data:`CHORD_CUT`; the last such point."""
    while it.rel > tol_rel:
        if not np.array_equal(active_mask(net, it.x, it.r).reshape(-1), lin.act):
            return it
        step = linear.resolve(it.r.reshape(-1)[lin.act])
        if step is None:
            return it
        full = np.zeros(lin.act.size)
        full[lin.act] = step
        trial = it.x + full.reshape(-1, 3)
        if net.ground:
            below = net.free[:, 2] & (trial[:, 2] < 0.0)
            trial[below, 2] = 0.0
        res, rel, r, energy = energy_state(net, trial)
        if not (np.isfinite(energy) and rel <= CHORD_CUT * it.rel):
            return it
        it = _Iterate(trial, res, rel, r, energy)
    return it


def newton_polish(
    net: Network,
    x: FloatNx3,
    *,
    tol_rel: float,
    max_iter: int = 15,
    rigid_free: bool = False,
    mu: float = 0.0,
    max_damped_steps: int | None = None,
    deadline: float | None = None,
) -> NewtonOutcome:
    """Damped Newton iterations from ``x`` until the relative residual is at most ``tol_rel``.

    ``rigid_free``: the supports leave rigid-body motions free; steps are kept orthogonal
    to those the tangent does not resist. ``mu``: initial damping (0 is plain Newton).
    ``max_damped_steps``: give up once this many steps needed damping (the start is outside
    Newton's region of fast convergence; relaxation is cheaper there). ``deadline``: a
    ``time.perf_counter()`` value after which no new iteration starts.
    """
    linear = SymmetricSolver()
    asm: Assembler | None = None
    cap = STEP_CAP * float(net.derived("median_length", lambda: np.median(net.rest_length) if net.n_members
                                       else np.sqrt(np.median(2 * net.membrane_area))))
    cur = _Iterate(x.copy(), *energy_state(net, x.copy()))
    energy0 = cur.energy
    damped = 0

    def outcome(converged: bool, iterations: int, reason: NewtonExit, factor: Factor | None = None) -> NewtonOutcome:
        return NewtonOutcome(cur.x, converged, iterations, cur.res, cur.rel, reason, energy0 - cur.energy, factor)

    for it in range(max_iter + 1):
        if cur.rel <= tol_rel:
            return outcome(True, it, NewtonExit.CONVERGED, Factor(asm, linear) if asm is not None else None)
        if it == max_iter:
            break
        if deadline is not None and time.perf_counter() > deadline:
            return outcome(False, it, NewtonExit.TIME)
        lin = _linearize(net, cur, asm, rigid_free)
        asm = lin.asm
        while True:
            found = _direction(lin, linear, mu, cap)
            nxt = _line_search(net, cur, *found, tol_rel) if found is not None else None
            if nxt is not None:
                if mu == 0.0 and lin.border is None and tol_rel < nxt.rel <= CHORD_FROM * cur.rel:
                    nxt = _chord(net, nxt, lin, linear, tol_rel)
                cur = nxt
                mu = 0.0 if mu < MU_OFF else mu * MU_SHRINK
                break
            if max_damped_steps is not None and damped >= max_damped_steps:
                return outcome(False, it, NewtonExit.TOO_FAR)
            damped += 1
            mu = max(mu * MU_GROW, MU_START)
            if mu > MU_MAX:
                return outcome(False, it, NewtonExit.NO_DESCENT)
    return outcome(False, max_iter, NewtonExit.BUDGET)
