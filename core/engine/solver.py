"""The form-finding front door: one function, one result type on every path.

``solve(network, options=...)`` runs kinetic-damping dynamic relaxation
(:mod:`core.engine.relax`) to a loose residual, then Newton with the tangent
stiffness (:mod:`core.engine.newton`) to the requested tolerance, falling back to
more relaxation when a Newton polish fails (from the polish's state when its
steps released energy: on large networks most of the way lies along soft modes
that Newton crosses in a few steps and relaxation in thousands); then the stability verdict
(:mod:`core.engine.stability`). Every exit returns a :class:`SolveResult` whose
status says how the solve ended and whose arrays are finite.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from core.engine.elements.contacts import CONTACT_HOLD, contact_forces, contact_gaps
from core.engine.linsolve import Factor
from core.engine.mechanics import member_state, unconstrained_modes
from core.engine.network import Network
from core.engine.newton import NewtonExit, NewtonOutcome, newton_polish
from core.engine.relax import RELAX_BUDGET, RELAX_CONVERGED, RELAX_DIVERGED, RelaxState, relax, starts_slack
from core.engine.stability import load_work_on_modes, stability
from core.engine.tangent import energy_state
from core.types import FloatM, FloatNx3
from core.versions import SOLVER_VERSION

__all__ = ["CONTACT_SETS", "SOLVER_VERSION", "SolveResult", "SolverOptions", "Status", "polish", "solve", "stopped_at"]

CHUNK_STEPS = 2000
"""Relaxation steps between checks of the wall clock and Newton attempts (at most)."""
CHUNK_WORK = 2e7
"""Member-steps in a chunk at most (about 0.2 s): a network of a million members checks the clock
every 20 steps, not every 2,000, so ``max_seconds`` bounds it too."""
RELAX_STIFFNESS_RATIO = 300.0
"""With non-linear member laws, relaxation runs on a copy whose linear members (the struts) are no
stiffer than this times the stiffest law member's nominal stiffness: a 14 mm carbon tube is about
1e5 times stiffer than its knit, which would take dynamic relaxation 1e5 steps; the softened copy
gives Newton a start as good in a few hundred, and Newton then solves the real network."""
CONTINUATION_STRAIN = 1e-2
"""A network of linear cables only whose cables would strain less than this under its loads relaxes
first on softened copies (:func:`_stiffness_ladder`): the relaxation's step count grows as the square
root of the cables' axial over their geometric stiffness, EA over T, the inverse of the strain."""
CONTINUATION_MAX_FACTOR = 1e3
"""The softest copy's stiffness is the network's over at most this factor; each next copy ten times stiffer."""
CONTINUATION_STEPS = 10_000
"""Relaxation steps at most on one softened copy before the next (stiffer) one takes over."""
LOAD_WORK_TOL = 1e-8
"""Relative work rate of the loads on a free rigid motion above which the network is a mechanism."""


class Status(StrEnum):
    CONVERGED = "converged"
    MAX_ITERATIONS = "max_iterations"
    DIVERGED = "diverged"
    MECHANISM = "mechanism"
    INVALID_INPUT = "invalid_input"
    TIMEOUT = "timeout"
    """The wall-clock safety cap ended the solve: where it stopped depends on the host's speed, so its
    state is no result (no metrics are reported from it)."""


MESSAGES = {
    Status.CONVERGED: "equilibrium found: relative residual {rel:.2e} <= tolerance {tol:.0e}",
    Status.MAX_ITERATIONS: "did not converge: {why}; relative residual {rel:.2e} > tolerance {tol:.0e}",
    Status.DIVERGED: "diverged: {why}",
    Status.MECHANISM: "mechanism: {why}",
    Status.INVALID_INPUT: "invalid input: {why}",
    Status.TIMEOUT: "timeout: {why}; the state is where the wall-clock cap stopped it, not a result",
}


@dataclass(frozen=True)
class SolverOptions:
    """How hard and how long to solve.

    tolerance : target relative residual: largest free-DOF imbalance over the largest member force
        or load (at least the force of a 1e-6 strain in the softest member, see Network.force_floor).
    max_iterations : relaxation steps at most (Newton steps are counted apart): the budget that decides
        how a solve ends, the same on every host.
    max_seconds : a safety cap on the wall clock, s, far above what the budgets take: a solve that
        reaches it ends ``timeout``, never with a result.
    newton : polish with Newton once relaxation reaches ``newton_start``; a polish that has not
        converged within ``max_newton_iterations`` hands back to relaxation, which tries again
        from a ten times smaller residual.
    perturbation : initial displacement added to the nodes (N, 3) or to every node (3,), m;
        the seed's upward bias is ``(0, 0, dz)`` here or a shaped field.
    initial_velocity : initial nodal velocity (N, 3) or (3,), m per relaxation step.
    compute_stability : compute the smallest tangent-stiffness eigenvalue.
    divergence_factor : a node moving farther than this times the network size has diverged.
    contact_sets : crossing contact by an active set (the closed contacts held, then released or closed by the
        signs of their reactions and gaps, solved again), in at most this many solves; 0: the one-sided penalty
        alone.
    """

    tolerance: float = 1e-9
    max_iterations: int = 200_000
    max_seconds: float = 600.0
    newton: bool = True
    newton_start: float = 1e-3
    max_newton_iterations: int = 15
    perturbation: Any = None
    initial_velocity: Any = None
    compute_stability: bool = True
    divergence_factor: float = 1e3
    contact_sets: int = 0

    def problems(self, n_nodes: int) -> list[str]:
        out = []
        if not (np.isfinite(self.tolerance) and 0.0 < self.tolerance < 1.0):
            out.append(f"solver.tolerance must be in (0, 1), got {self.tolerance}")
        if self.max_iterations < 0:
            out.append(f"solver.max_iterations must be >= 0, got {self.max_iterations}")
        if not self.max_seconds > 0:
            out.append(f"solver.max_seconds must be > 0, got {self.max_seconds}")
        for name in ("perturbation", "initial_velocity"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = np.asarray(value, dtype=np.float64)
            if arr.shape not in ((3,), (n_nodes, 3)):
                out.append(f"solver.{name} must have shape (3,) or ({n_nodes}, 3), got {arr.shape}")
            elif not np.all(np.isfinite(arr)):
                out.append(f"solver.{name} must be finite")
        return out


@dataclass(frozen=True)
class SolveResult:
    """How a solve ended, and the state it ended in (always finite)."""

    status: Status
    message: str
    nodes: FloatNx3
    forces: FloatM
    lengths: FloatM
    iterations: int
    newton_iterations: int
    residual_abs: float
    residual_rel: float
    solve_ms: float
    stable: bool | None
    min_stiffness_eigenvalue: float | None
    solver_version: str = SOLVER_VERSION
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status is Status.CONVERGED

    def to_dict(self) -> dict[str, Any]:
        """The result JSON of ``knitshell formfind --json``."""
        return {
            "status": self.status.value,
            "message": self.message,
            "iterations": self.iterations,
            "newton_iterations": self.newton_iterations,
            "residual_abs": self.residual_abs,
            "residual_rel": self.residual_rel,
            "solve_ms": self.solve_ms,
            "stable": self.stable,
            "min_stiffness_eigenvalue": self.min_stiffness_eigenvalue,
            "solver_version": self.solver_version,
            "nodes": self.nodes.tolist(),
            "members": [
                {"force": float(f), "length": float(L)}
                for f, L in zip(self.forces, self.lengths, strict=True)
            ],
        }


def _finite_or(value: float, fallback: float) -> float:
    return float(value) if np.isfinite(value) else fallback


def _result(
    net: Network,
    x: FloatNx3,
    status: Status,
    why: str,
    options: SolverOptions,
    t0: float,
    iterations: int,
    newton_iterations: int,
    rigid_free: bool,
    factor: Factor | None = None,
) -> SolveResult:
    if not np.all(np.isfinite(x)):
        x = net.nodes.copy()
    res, rel, r, _ = energy_state(net, x)  # compiled; the reference twins agree to round-off (tests/unit/engine)
    _, lengths, forces = member_state(net, x)
    res = _finite_or(res, float(np.finfo(float).max))
    rel = _finite_or(rel, float(np.finfo(float).max))
    if status is Status.CONVERGED and not rel <= options.tolerance:
        status, why = Status.MAX_ITERATIONS, "the final state does not meet the tolerance"
    stable: bool | None = None
    lam: float | None = None
    if options.compute_stability and status in (Status.CONVERGED, Status.MAX_ITERATIONS):
        st = stability(net, x, rigid_free, factor, r)
        lam = _finite_or(st.min_eigenvalue, 0.0)
        stable = bool(st.stable) and status is Status.CONVERGED
        if status is Status.MAX_ITERATIONS and st.singular:
            status = Status.MECHANISM
            why = f"the tangent stiffness is singular (smallest eigenvalue {lam:.3e} N/m) and {why}"
    message = MESSAGES[status].format(rel=rel, tol=options.tolerance, why=why)
    return SolveResult(
        status=status,
        message=message,
        nodes=np.asarray(x, dtype=np.float64),
        forces=np.asarray(forces, dtype=np.float64),
        lengths=np.asarray(lengths, dtype=np.float64),
        iterations=int(iterations),
        newton_iterations=int(newton_iterations),
        residual_abs=res,
        residual_rel=rel,
        solve_ms=(time.perf_counter() - t0) * 1e3,
        stable=stable,
        min_stiffness_eigenvalue=lam,
    )


def _mode_name(mode: np.ndarray, n: int) -> str:
    m = mode.reshape(n, 3)
    trans = m.mean(axis=0)
    if np.linalg.norm(trans) > 0.5 * np.sqrt(np.mean(np.sum(m * m, axis=1))):
        axis = "xyz"[int(np.argmax(np.abs(trans)))]
        return f"translation along {axis}"
    return "a rigid rotation"


class _Finish(Protocol):
    def __call__(self, x: FloatNx3, status: Status, why: str, it: int = 0, nit: int = 0, modes: bool = False,
                 factor: Factor | None = None) -> SolveResult: ...


def solve(net: Network, *, options: SolverOptions | None = None) -> SolveResult:
    """Bring ``net`` to static equilibrium. Never raises for a valid :class:`Network`."""
    opts = options or SolverOptions()
    t0 = time.perf_counter()

    def finish(x: FloatNx3, status: Status, why: str, it: int = 0, nit: int = 0, modes: bool = False,
               factor: Factor | None = None) -> SolveResult:
        return _result(net, x, status, why, opts, t0, it, nit, modes, factor)

    problems = _input_problems(net, opts)
    if problems:
        return finish(net.nodes, Status.INVALID_INPUT, problems)
    modes = unconstrained_modes(net)
    if modes.shape[1] and load_work_on_modes(net, modes) > LOAD_WORK_TOL:
        works = np.abs(modes.T @ net.loads.reshape(-1))
        name = _mode_name(modes[:, int(np.argmax(works))], net.n_nodes)
        return finish(
            net.nodes,
            Status.MECHANISM,
            f"the supports leave {modes.shape[1]} rigid-body motion(s) free "
            f"({name}) and the loads push the network along it",
        )
    if opts.contact_sets and len(net.contacts):
        return _contact_set(net, opts, t0)
    return _relax_and_polish(net, opts, bool(modes.shape[1]), finish, t0)


CONTACT_SETS = 8
"""Solves of the contact active set a shell's equilibria take at most (``SolverOptions.contact_sets``)."""
CONTACT_RELEASE = 1e-6
"""A held contact pulling harder than this share of the largest member force is released."""


def _contact_set(net: Network, opts: SolverOptions, t0: float) -> SolveResult:
    """The active-set method for crossing contact: the contacts closed at the start held closed both ways (a
    smooth problem, which Newton converges on where a one-sided penalty's kink has the set flip from step to
    step), solved; then each held contact that pulls released, each other one that overlaps held, and solved
    again from there, until the set holds (at most ``opts.contact_sets`` solves). Each contact's reaction
    sign is checked, as an active-set method for inequality constraints does (Nocedal and Wright, Numerical
    Optimization, 2nd ed., Sec. 16.5); the penalty holds each closed contact in place of a multiplier."""
    inner = replace(opts, contact_sets=0)
    gap = net.contact_gap
    held = contact_gaps(net.nodes, net.contacts, gap, net.contact_sign) < CONTACT_HOLD * np.abs(gap)
    x = net.nodes
    iterations = newton = 0
    res: SolveResult | None = None
    for round_ in range(opts.contact_sets):
        res = solve(net.at(x).with_held_contacts(held), options=inner)
        iterations += res.iterations
        newton += res.newton_iterations
        if not res.converged:
            break
        x = res.nodes
        inner = replace(inner, perturbation=None, initial_velocity=None)
        lam = contact_forces(x, net.contacts, gap, net.contact_sign, net.contact_stiffness, held)[1]
        g = contact_gaps(x, net.contacts, gap, net.contact_sign)
        scale = max(float(np.abs(res.forces).max(initial=0.0)), net.force_floor())
        release = held & (lam < -CONTACT_RELEASE * scale)
        close = ~held & (g < 0.0)
        if not (release.any() or close.any()):
            return _with_set(res, t0, iterations, newton, round_ + 1, held)
        held = (held & ~release) | close
    assert res is not None
    if res.converged:
        res = replace(res, status=Status.MAX_ITERATIONS,
                      message=f"the contact set did not settle in {opts.contact_sets} solves (contacts still "
                              f"released or closed in the last)")
    return _with_set(res, t0, iterations, newton, opts.contact_sets, held)


def _with_set(res: SolveResult, t0: float, iterations: int, newton: int, rounds: int, held: np.ndarray
              ) -> SolveResult:
    return replace(res, iterations=iterations, newton_iterations=newton, solve_ms=(time.perf_counter() - t0) * 1e3,
                   extra={**res.extra, "contact_sets": rounds, "contacts_closed": int(held.sum()),
                          "contacts_held": [bool(h) for h in held]})


def stopped_at(net: Network, x: FloatNx3, options: SolverOptions, why: str, iterations: int = 0,
               newton_iterations: int = 0, status: Status = Status.MAX_ITERATIONS) -> SolveResult:
    """The result for a state ``x`` that a stage outside :func:`solve` ended at without converging (a
    resolution level's Newton from the coarser form): the same residuals, stability verdict and message
    as a solve that ran out of steps (or time, ``status`` TIMEOUT) there."""
    rigid_free = bool(unconstrained_modes(net).shape[1])
    return _result(net, x, status, why, options, time.perf_counter(), iterations, newton_iterations, rigid_free)


def polish(net: Network, *, options: SolverOptions, rigid_free: bool = False) -> SolveResult:
    """Newton steps alone from ``net.nodes`` (at most ``options.max_newton_iterations``, undamped as long as
    they can be, no relaxation): for a start known to be near equilibrium (a coarser level's form). Ends
    converged, out of steps (``max_iterations``; ``extra["newton_exit"]`` says how Newton stopped) or at
    the safety cap. ``rigid_free``: steps kept off the rigid motions the tangent does not resist."""
    t0 = time.perf_counter()
    out = newton_polish(net, net.nodes, tol_rel=options.tolerance, max_iter=options.max_newton_iterations,
                        rigid_free=rigid_free, deadline=t0 + options.max_seconds)
    if out.converged:
        status, why = Status.CONVERGED, ""
    elif out.reason is NewtonExit.TIME:
        status, why = Status.TIMEOUT, f"the safety cap of {options.max_seconds:g} s was reached in a Newton polish"
    else:
        status, why = Status.MAX_ITERATIONS, f"Newton stopped after {out.iterations} steps: {out.reason.value}"
    found = _result(net, out.x, status, why, options, t0, 0, out.iterations, rigid_free, out.factor)
    return replace(found, extra={"newton_exit": out.reason.value})


def _timed_out(t0: float, options: SolverOptions) -> bool:
    return time.perf_counter() - t0 > options.max_seconds


def _input_problems(net: Network, options: SolverOptions) -> str:
    """What makes the options or the network unsolvable, as one message ("" when nothing)."""
    problems = options.problems(net.n_nodes)
    connected = np.zeros(net.n_nodes, dtype=bool)
    connected[net.edges.reshape(-1)] = True
    connected[net.membranes.reshape(-1)] = True
    loose = np.flatnonzero(~connected & net.free.any(axis=1))
    if loose.size:
        problems.append(f"node {int(loose[0])} is free but joined to no member or membrane")
    return "; ".join(problems)


def _start(net: Network, options: SolverOptions) -> RelaxState:
    """The relaxation's start: the given nodes, perturbed, lifted onto the ground, with a velocity."""
    x = net.nodes.copy()
    if options.perturbation is not None:
        x = x + np.where(net.free, np.broadcast_to(np.asarray(options.perturbation, float), x.shape), 0.0)
    if net.ground:
        x[:, 2] = np.where(net.free[:, 2], np.maximum(x[:, 2], 0.0), x[:, 2])
    v = None
    if options.initial_velocity is not None:
        v = np.where(net.free, np.broadcast_to(np.asarray(options.initial_velocity, float), x.shape), 0.0)
    return RelaxState(x, v)


def _softened(net: Network) -> Network:
    """The network relaxation runs on: ``net`` itself, or with non-linear laws its struts softened
    to RELAX_STIFFNESS_RATIO times the stiffest law member (see there)."""
    if net.laws is None:
        return net
    has_law = net.laws.index[:, 0] >= 0
    linear = ~has_law
    if not has_law.any() or not linear.any():
        return net
    k_law = float(np.max(net.ea[has_law] / net.rest_length[has_law]))
    cap = RELAX_STIFFNESS_RATIO * k_law * net.rest_length
    ea = np.where(linear, np.minimum(net.ea, cap), net.ea)
    return replace(net, ea=ea)  # bent struts keep their bending: it is what they resist with


def _load_strain(net: Network) -> float:
    """The largest ``|f| / (n EA)`` over the loaded free nodes (n cables of which the stiffest has EA): a lower
    bound of the strain the loads cause, computed once per network (it does not depend on the positions)."""
    def compute() -> float:
        ends = net.edges.reshape(-1)
        count = np.bincount(ends, minlength=net.n_nodes)
        stiffest = np.zeros(net.n_nodes)
        order = np.argsort(ends, kind="stable")  # each node's cables in a run: the stiffest per run
        runs = np.flatnonzero(np.r_[True, ends[order][1:] != ends[order][:-1]])
        stiffest[ends[order][runs]] = np.maximum.reduceat(np.repeat(net.ea, 2)[order], runs)
        load = np.linalg.norm(np.where(net.free, net.loads, 0.0), axis=1)
        loaded = (load > 0.0) & (count > 0)
        return float(np.max(load[loaded] / (count[loaded] * stiffest[loaded]), initial=0.0))
    return float(net.derived("load_strain", compute))


def _stiffness_ladder(net: Network, x: FloatNx3) -> list[float]:
    """Softening factors, softest first, for a stiffness continuation of the relaxation; none for most
    networks.

    Only a network of linear tension-only cables (no struts, laws, hinges, contacts, folds or membranes)
    qualifies:
    its energy, a sum of ``EA/(2 L0) max(0, |d| - L0)^2`` less the loads' work, is convex in the
    positions, so it has one equilibrium and the path taken to it cannot change which (a strut's
    compression breaks the convexity: a shell's form depends on the path, so it keeps its plain
    relaxation). A hanging net of stiff cables is where the plain relaxation crawls (hanging-net-60:
    35,644 steps): relaxed first on copies a thousand, a hundred and ten times softer, each from the last
    one's form, the same equilibrium takes 4,771. The strain is estimated as the larger of the
    cables' largest strain at the start (a prestressed net) and each loaded node's load over its cables'
    stiffness, ``|f| / (n EA)`` (a lower bound); the softest factor brings that to CONTINUATION_STRAIN."""
    if (net.laws is not None or not net.is_cable.all() or len(net.hinges) or len(net.contacts)
            or len(net.folds) or len(net.membranes) or not np.any(net.loads[net.free.any(axis=1)])):
        return []
    lengths = np.linalg.norm(x[net.edges[:, 1]] - x[net.edges[:, 0]], axis=1)
    prestrain = float(np.max((lengths - net.rest_length) / net.rest_length, initial=0.0))
    strain = max(prestrain, _load_strain(net))
    if not strain > 0.0:
        return []
    factor = min(CONTINUATION_MAX_FACTOR, CONTINUATION_STRAIN / strain)
    ladder = []
    while factor >= 10.0 - 1e-9:
        ladder.append(factor)
        factor /= 10.0
    return ladder


def _continuation(net: Network, state: RelaxState, options: SolverOptions, target: float, limit: float,
                  slack: bool, t0: float) -> tuple[int, RelaxState]:
    """Relax ``state`` on the softened copies of :func:`_stiffness_ladder`, softest first, each to
    ``target`` or CONTINUATION_STEPS; returns the steps taken and the state the network's own
    relaxation goes on from (the start again when a copy diverged)."""
    steps = 0
    for factor in _stiffness_ladder(net, state.x):
        softer = replace(net, ea=net.ea / factor)
        state.members = None  # the member arrays hold the stiffness
        taken, code = 0, RELAX_BUDGET
        while code == RELAX_BUDGET and taken < CONTINUATION_STEPS and steps < options.max_iterations \
                and not _timed_out(t0, options):
            budget = min(CHUNK_STEPS, CONTINUATION_STEPS - taken, options.max_iterations - steps)
            it, code, _, _ = relax(softer, state, tol_rel=target, max_iter=budget, limit=limit, slack_start=slack)
            taken += it
            steps += it
        state.members = None
        if code == RELAX_DIVERGED or not np.all(np.isfinite(state.x)):
            return steps, _start(net, options)
        state.v[:] = 0.0  # each copy starts at rest in the last one's form
        state.ke[0] = 0.0
    return steps, state


def _newton_ending(out: NewtonOutcome, x: FloatNx3, x0: FloatNx3, limit: float, options: SolverOptions,
                   finish: _Finish, steps: int, newton_steps: int, rigid_free: bool) -> SolveResult | None:
    """The result a Newton polish from ``x`` ends the solve with (converged, diverged far away, or at the
    safety cap), or None when the relaxation goes on."""
    if out.converged and float(np.max(np.abs(out.x - x0))) > limit:
        return finish(x, Status.DIVERGED,
                      f"the only equilibrium near the start lies more than {options.divergence_factor:g} "
                      f"times the network size ({limit:.3g} m) away: the loads cannot be resisted", steps, newton_steps)
    if out.converged:
        return finish(out.x, Status.CONVERGED, "", steps, newton_steps, rigid_free, out.factor)
    if out.reason is NewtonExit.TIME:
        why = f"the safety cap of {options.max_seconds:g} s was reached in a Newton polish after " \
              f"{steps} relaxation and {newton_steps} Newton steps"
        return finish(out.x, Status.TIMEOUT, why, steps, newton_steps)
    return None


class _Best:
    """The state nearest equilibrium (least relative residual) that a solve has had: what it returns
    when its budget runs out, so that the relaxation fallback never hands back a state farther from
    equilibrium than one it had (a Newton polish that got to 2e-11 before relaxation wandered off)."""

    def __init__(self, net: Network, x: FloatNx3) -> None:
        self.net = net
        self.x = x.copy()
        self.rel = energy_state(net, x)[1] if np.all(np.isfinite(x)) else np.inf

    def offer(self, x: FloatNx3, rel: float | None = None) -> None:
        if not np.all(np.isfinite(x)):
            return
        rel = energy_state(self.net, x)[1] if rel is None else rel
        if rel < self.rel:
            self.x, self.rel = x.copy(), rel

    def ending(self, x: FloatNx3, why: str) -> tuple[FloatNx3, str]:
        """(the state to return, the reason) for a solve that ends at ``x`` out of steps."""
        self.offer(x)
        if self.x is x or np.array_equal(self.x, x):
            return x, why
        return self.x, f"{why}; the state returned is the nearest to equilibrium it had (relative residual " \
                       f"{self.rel:.2e}), not where the relaxation ended"


def _relax_and_polish(net: Network, options: SolverOptions, rigid_free: bool, finish: _Finish,
                      t0: float) -> SolveResult:
    """Relax in chunks to the Newton start, polish; after a failed polish relax on to a tighter
    start. Ends converged, diverged, out of steps (in the best state it had), or at the safety cap."""
    state = _start(net, options)
    best = _Best(net, state.x)
    soft = _softened(net)
    x0 = state.x.copy()
    slack = starts_slack(net, state.x)
    limit = options.divergence_factor * net.size()
    target = max(options.newton_start, options.tolerance) if options.newton else options.tolerance
    steps = 0
    newton_steps = 0
    why = "relaxation step budget used"
    # a start already as near equilibrium as relaxation would bring it (a warm start, a finer level
    # from a polished coarser one) goes to Newton at once: relaxation runs on the softened struts, in
    # whose balance that start is far out
    near = options.newton and options.initial_velocity is None and target > options.tolerance \
        and energy_state(net, state.x)[1] <= target
    if not near:
        steps, state = _continuation(net, state, options, target, limit, slack, t0)
    while True:
        if _timed_out(t0, options):
            why = f"the safety cap of {options.max_seconds:g} s was reached after {steps} relaxation and " \
                  f"{newton_steps} Newton steps"
            return finish(state.x, Status.TIMEOUT, why, steps, newton_steps)
        chunk = max(16, min(CHUNK_STEPS, int(CHUNK_WORK / max(1, net.n_members))))
        budget = min(chunk, options.max_iterations - steps)
        backup = state.x.copy()
        if near:
            it, code, near = 0, RELAX_CONVERGED, False
        else:
            it, code, _, _ = relax(soft, state, tol_rel=target, max_iter=budget, limit=limit, slack_start=slack)
        steps += it
        if code == RELAX_DIVERGED:
            bad = not np.all(np.isfinite(state.x))
            return finish(
                backup if bad else state.x,
                Status.DIVERGED,
                "forces became non-finite" if bad else
                f"a node moved more than {options.divergence_factor:g} times the network size "
                f"({limit:.3g} m) after {steps} steps: the loads cannot be resisted",
                steps,
                newton_steps,
            )
        if code == RELAX_CONVERGED:
            if target <= options.tolerance:
                return finish(state.x, Status.CONVERGED, "", steps, newton_steps, rigid_free)
            out = newton_polish(
                net,
                state.x,
                tol_rel=options.tolerance,
                max_iter=options.max_newton_iterations,
                rigid_free=rigid_free,
                max_damped_steps=None if target <= options.tolerance * 10 else 2,
                deadline=t0 + options.max_seconds,
            )
            newton_steps += out.iterations
            ended = _newton_ending(out, state.x, x0, limit, options, finish, steps, newton_steps, rigid_free)
            if ended is not None:
                return ended
            best.offer(out.x, out.residual_rel)
            why = f"Newton polish failed ({out.reason}), relaxation alone could not finish"
            if out.energy_drop > 0.0:
                state = RelaxState(out.x)  # relax on from where the Newton steps got to
            target = max(target * 0.1, options.tolerance)
        if steps >= options.max_iterations:
            x, why = best.ending(state.x, why)
            return finish(x, Status.MAX_ITERATIONS, why, steps, newton_steps, rigid_free)
