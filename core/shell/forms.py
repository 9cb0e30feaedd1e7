"""How a shell is form-found: the strategies, each calling the engine's front door only.

- :func:`form_find` picks one for the design;
- a resolution level is found through the coarser levels (:func:`through_levels`): level 0 from the
  flat start, then each finer level from the one before it interpolated onto its nodes, Newton first
  (:func:`from_coarse`);
- with crossing contact in two steps, as the shell is built (:func:`with_crossings`): the struts first
  as straight axial members, then from that form with the crossings bending and bearing;
- a piece on a table (:func:`on_table`): form-found free and weightless, then laid on its face under
  its own weight;
- a physical shell on its feet under its weight (:func:`along_gravity`): the weightless form first, then
  the struts set into their sockets, then gravity ramped up in steps, each from the last, continued through
  limit points (each located by bisection and reported) while the branch it lands on stands.

Every solve that reaches the wall-clock safety cap raises :class:`TimedOut`: where it stopped depends on
the host's speed, so no strategy goes on from it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from core.engine import (
    CONTACT_SETS,
    Network,
    SolveResult,
    SolverOptions,
    Status,
    contact_gradient,
    polish,
    solve,
    stopped_at,
)
from core.shell.cable_net import CableNet, barycentric, cable_net, locate, resolution_ladder
from core.shell.crossings import Laps, find_laps, membrane_normals
from core.shell.design import Design
from core.shell.metrics import shape_metrics
from core.shell.model import ShellModel, build_model
from core.shell.pattern import StrutPattern
from core.types import FloatArray

__all__ = ["GRAVITY_STEPS", "Level", "TimedOut", "along_gravity", "checked", "crossings_along_gravity", "form_find",
           "interpolate", "laid_on_table"]

LEVEL_NEWTON_STEPS = 100
"""Newton steps the first refined level tries from level 0's form before it relaxes from there instead:
level 0 is far from the membrane's answer (docs/studies/resolution.md)."""
REFINED_NEWTON_STEPS = 400
"""...and a level from a refined coarser level, which is near its answer: Newton needs more than 100 steps
there, most of them spent while some thousand cables go slack or taut, and then converges."""
CROSSING_NEWTON_STEPS = 40
"""Newton steps at least for the crossing model from the axial struts' form (near an equilibrium,
where relaxation crawls along the struts' bending)."""
CROSSING_RELAX_STEPS = 2_000_000
"""Relaxation steps at most for the weightless form with crossing contact from the axial struts' form: the struts
slide on each other to an equilibrium tens of centimetres away (the pavilion's, 1.4 million steps with the
engine's stiffest contacts), where Newton from that start crawls along the soft sliding modes."""
TABLE_RELAX_STEPS = 2_000_000
"""Relaxation steps at most for a piece laid on the table: its slack knit settles onto the floor."""
TABLE_NEWTON_STEPS = 60
TABLE_NEWTON_START = 1e-6
"""Relative residual the relaxation reaches before Newton on the table: from looser starts Newton
(penalty contacts, where the relaxation holds reactions) ran out of damped steps again and again."""


GRAVITY_STEPS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""The gravity multiples the path steps through from the weightless form."""
LIMIT_BISECTIONS = 4
"""Bisections of a failed gravity step: the snap-through load to a sixteenth of the step."""
SNAP_JUMP = 0.05
"""A step whose form moves a node farther than this share of the footprint has snapped through."""
OTHER_EQUILIBRIUM = 0.01
"""Share of the footprint by which another start's equilibrium must differ to be reported as another one."""
GRAVITY_SOLVER = SolverOptions(tolerance=1e-9, newton_start=1.0, max_newton_iterations=40, max_iterations=100_000,
                               contact_sets=CONTACT_SETS)
"""Each step from the last standing form: Newton first, relaxation only if it fails."""


class TimedOut(Exception):
    """A solve reached the wall-clock safety cap (``result.status`` is ``timeout``)."""

    def __init__(self, result: SolveResult, stage: str) -> None:
        super().__init__(f"{stage}: {result.message}")
        self.result = result
        self.stage = stage


def checked(result: SolveResult, stage: str) -> SolveResult:
    """``result``, unless it timed out: then :class:`TimedOut`."""
    if result.status is Status.TIMEOUT:
        raise TimedOut(result, stage)
    return result


@dataclass(frozen=True, eq=False)
class Level:
    """One resolution level of a multilevel form-finding: its net, model, solve and form metrics."""

    net: CableNet
    model: ShellModel
    result: SolveResult
    metrics: dict[str, Any]


@dataclass(frozen=True)
class _Builder:
    """The models a strategy builds at each level: the design's, with the ground and weight it is
    found with (a piece form-found free has neither)."""

    pattern: StrutPattern
    design: Design
    ground: bool
    weighted: bool

    def model(self, net: CableNet, *, contact: bool, laps: Laps | None = None) -> ShellModel:
        return build_model(self.pattern, net, self.design, contact=contact, ground=self.ground,
                           weighted=self.weighted, laps=laps)


def form_find(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, opts: SolverOptions,
              levels: list[Level]) -> tuple[SolveResult, ShellModel]:
    """The design's form on ``model`` (built on ``net``) by the strategy it needs, and the model it was found on
    (``model``, or with crossing contact on the triangles one with the laps its form has); the resolution levels
    it went through into ``levels``."""
    build = _Builder(pattern, design, design.feet != "none", design.weighted)
    gravity = design.membrane_model == "physical" and design.weighted and build.ground
    if design.crossing_contact and gravity and design.feet != "table" and net.resolution is None:
        return crossings_along_gravity(build, net, model, opts)
    return _form_find(design, build, net, model, opts, levels, gravity), model


def _form_find(design: Design, build: _Builder, net: CableNet, model: ShellModel, opts: SolverOptions,
               levels: list[Level], gravity: bool) -> SolveResult:
    if design.crossing_contact and design.feet == "table":
        return on_table(build, net, model, opts)
    if design.crossing_contact:
        return with_crossings(build, net, model, opts, levels)
    if net.resolution is None and gravity:
        return along_gravity(model, opts)
    if net.resolution is None:
        found = checked(solve(model.pinned, options=opts), "form-finding")
    else:
        found = through_levels(build, net, model, opts, levels, gravity=gravity)
        if gravity:
            return found
    return replace(found, nodes=model.seat(found.nodes))  # the struts set into their sockets in the form


def interpolate(coarse: CableNet, x: FloatArray, fine: CableNet) -> FloatArray:
    """The fine net's membrane nodes placed on the coarse form ``x`` (its membrane nodes first): each at
    its flat barycentric coordinates in the coarse flat triangle that holds it (the strut ends are
    shared, so they stay where they are)."""
    at = locate(fine.nodes, coarse.nodes, coarse.triangles)
    out = np.zeros((fine.n_nodes, 3))
    ok = at >= 0
    lam = barycentric(fine.nodes[ok], coarse.nodes, coarse.triangles, at[ok])
    corners = coarse.triangles[at[ok]]
    out[ok] = np.einsum("pk,pkj->pj", lam, x[corners])
    if not ok.all():  # cannot happen for nested levels of one membrane; kept finite all the same
        out[~ok, :2] = fine.nodes[~ok]
    return out


def through_levels(build: _Builder, net: CableNet, model: ShellModel, opts: SolverOptions,
                   levels: list[Level], *, gravity: bool = False) -> SolveResult:
    """Form-find a resolution level through the coarser ones (see :func:`resolution_ladder`), the
    struts axial: every level's solve and metrics go into ``levels``, the last is ``net``'s (on
    ``model``). The coarser levels are what the error estimate needs anyway. ``gravity``: the levels are
    found weightless, each from the coarser one's weightless form, and each then takes the gravity path
    (:func:`along_gravity`) from its own; the levels record the weighted forms."""
    coarse = cable_net(build.pattern, build.design, resolution=None)
    ladder = resolution_ladder(float(net.resolution or 0.0), coarse)
    light = replace(build, weighted=False) if gravity else build
    prev_net, prev = coarse, None
    for h in [None, *ladder]:
        last = h == ladder[-1]
        cur_net = coarse if h is None else net if last else cable_net(build.pattern, build.design, resolution=h)
        heavy = model if last else build.model(cur_net, contact=False)
        cur = light.model(cur_net, contact=False) if gravity else heavy
        # the verdict is the finest level's; relaxation's step budget grows with the nodes
        level_opts = replace(opts, compute_stability=opts.compute_stability and last,
                             max_iterations=opts.max_iterations * max(1, cur_net.n_nodes // coarse.n_nodes))
        if prev is None:
            result = checked(solve(cur.pinned, options=replace(level_opts, perturbation=cur.perturbation)),
                             "form-finding level 0")
        else:
            result = from_coarse(cur, cur_net, prev_net, prev, level_opts)
        prev_net, prev = cur_net, result
        if gravity:
            result = along_gravity(heavy, level_opts, start=result)
        levels.append(Level(cur_net, heavy, result, shape_metrics(build.design, build.pattern, cur_net, heavy,
                                                                  result)))
    return levels[-1].result


def _coarse_start(cur: ShellModel, cur_net: CableNet, prev_net: CableNet, prev: SolveResult) -> FloatArray:
    """The coarser level's form on this level's nodes: supports in place, a pocket's tied nodes at
    their rest distance from the strut end."""
    x = np.array(cur.network.nodes)
    x[:cur_net.n_nodes] = interpolate(prev_net, prev.nodes[:prev_net.n_nodes], cur_net)
    fixed = cur.network.fixed
    x[fixed] = cur.network.nodes[fixed]
    if cur.n_ties:  # a pocket's nodes at their rest distance from the strut end, along the coarse form
        s = cur.n_struts
        ties = cur.network.edges[s:s + cur.n_ties]
        d = x[ties[:, 1]] - x[ties[:, 0]]
        length = np.linalg.norm(d, axis=1)
        rest = cur.network.rest_length[s:s + cur.n_ties]
        x[ties[:, 1]] = x[ties[:, 0]] + d * (rest / np.where(length > 0, length, 1.0))[:, None]
    return x


def from_coarse(cur: ShellModel, cur_net: CableNet, prev_net: CableNet, prev: SolveResult,
                opts: SolverOptions) -> SolveResult:
    """A level's solve from the coarser level's form, Newton first; where that does not converge,
    relaxation and Newton from the same start (not the flat one: it is nearer). Where the relaxation
    ends farther from equilibrium than Newton got, the level keeps Newton's state, and says so."""
    start = cur.pinned.at(_coarse_start(cur, cur_net, prev_net, prev))
    steps = LEVEL_NEWTON_STEPS if prev_net.resolution is None else REFINED_NEWTON_STEPS
    newton = checked(polish(start, options=replace(opts, max_newton_iterations=steps, compute_stability=False)),
                     "Newton from the coarser level")
    begin = start.at(newton.nodes) if newton.converged else start
    result = checked(solve(begin, options=replace(opts, perturbation=None, newton_start=1.0 if newton.converged
                                                  else opts.newton_start)), "form-finding a level")
    spent = newton.solve_ms
    if not result.converged and newton.residual_rel < result.residual_rel:
        why = (f"Newton from the coarser level's form stalled after {newton.newton_iterations} steps "
               f"({newton.extra['newton_exit']}) at relative residual {newton.residual_rel:.2e}, and relaxation "
               f"from that start ended at {result.residual_rel:.2e}")
        kept = stopped_at(start, newton.nodes, opts, why, result.iterations, result.newton_iterations)
        spent += result.solve_ms
        result = kept
    return replace(result, solve_ms=result.solve_ms + spent,
                   newton_iterations=result.newton_iterations + newton.newton_iterations)


def with_crossings(build: _Builder, net: CableNet, model: ShellModel, opts: SolverOptions,
                   levels: list[Level]) -> SolveResult:
    """Crossing contact in two steps, as the shell is built: the struts first as straight axial members
    from the flat start (a strut hinged at its crossing would fold at half its length, where the flat
    start holds it), then from that form with the crossings bending and bearing (``model``), each strut
    moved whole off the struts it passes through (a kink of the gap at a crossing node left kilonewtons of
    residual, and the course-first table piece converged from no start)."""
    plain = build.model(net, contact=False)
    first = checked(solve(plain.network, options=replace(opts, perturbation=plain.perturbation)), "axial struts") \
        if net.resolution is None else through_levels(build, net, plain, opts, levels)
    if not first.converged:
        members = model.network.n_members  # the failure, on the crossing model's nodes and members
        return replace(first, nodes=model.crossing_start(first.nodes), forces=np.zeros(members),
                       lengths=np.zeros(members))
    start = model.network.at(model.crossing_start(first.nodes, whole=True))
    # from near an equilibrium Newton goes first: relaxation crawls along the struts' bending
    second = checked(solve(start, options=replace(opts, perturbation=None, newton_start=1.0, max_newton_iterations=max(
        opts.max_newton_iterations, CROSSING_NEWTON_STEPS))), "crossing contact")
    return replace(second, solve_ms=second.solve_ms + first.solve_ms, iterations=second.iterations + first.iterations,
                   newton_iterations=second.newton_iterations + first.newton_iterations)


def crossings_along_gravity(build: _Builder, net: CableNet, model: ShellModel, opts: SolverOptions
                            ) -> tuple[SolveResult, ShellModel]:
    """A physical shell with crossing contact on its feet, and the model it was found on: the weightless form with
    the struts as straight axial members and the feet free to turn; there the laps between units found (struts
    that pass within :data:`core.shell.crossings.LAP_CAPTURE` gaps of each other) and the model built again with a
    contact at each (triangles); the crossings and laps bending and bearing from that form, still weightless, by
    the contacts' active set; then the struts set into their sockets and gravity ramped as :func:`along_gravity`
    does."""
    plain = build.model(net, contact=False)
    first = checked(solve(plain.pinned.with_loads(np.zeros_like(plain.network.loads)),
                          options=replace(opts, perturbation=plain.perturbation)), "weightless form, axial struts")
    if not first.converged:
        members = model.network.n_members
        failed = replace(first, nodes=model.crossing_start(first.nodes[:plain.n_body]), forces=np.zeros(members),
                         lengths=np.zeros(members))
        return replace(failed, extra={**failed.extra, "path": "weightless form, axial struts", "standing_load": 0.0,
                                      "snap_through_load": None, "snaps": [], "laps": 0}), model
    laps = None
    if model.triangles and build.design.crossing_laps:
        s = model.n_struts
        sides = membrane_normals(first.nodes, net.triangles, net.nodes, 2 * s)
        laps = find_laps(first.nodes[:2 * s], s, build.design.contact_gap, model.contact_struts, sides)
        model = build.model(net, contact=True, laps=laps)
    light = model.pinned.with_loads(np.zeros_like(model.network.loads))
    start = light.at(model.crossing_start(first.nodes[:plain.n_body], whole=True))
    second = checked(solve(start, options=replace(
        opts, perturbation=None, contact_sets=CONTACT_SETS,
        max_iterations=max(opts.max_iterations, CROSSING_RELAX_STEPS),
        max_newton_iterations=max(opts.max_newton_iterations, CROSSING_NEWTON_STEPS))),
        "weightless form, crossing contact")
    found = along_gravity(model, opts, start=second)
    found = replace(found, extra={**found.extra, "laps": 0 if laps is None else len(laps.pairs)})
    steps = (found.iterations + second.iterations + first.iterations,
             found.newton_iterations + second.newton_iterations + first.newton_iterations)
    return replace(found, solve_ms=found.solve_ms + second.solve_ms + first.solve_ms, iterations=steps[0],
                   newton_iterations=steps[1]), model


def on_table(build: _Builder, net: CableNet, model: ShellModel, opts: SolverOptions) -> SolveResult:
    """``feet: table`` with crossing contact: the piece form-found free and weightless first, then laid
    on ``design.table_face`` and solved under its own weight with the floor under it (``model``).

    From the flat start on the floor the crossings must lift the whole piece off it at once, and
    neither Newton nor relaxation got there. The free piece's curl is a zero-energy motion; on the
    table its weight takes that motion out, and each order settles to one form from either start
    (``benchmarks.contact``). A resolution level's coarser levels are the free piece's, so this form has
    no error estimate."""
    free = replace(build, ground=False, weighted=False)
    found_free = with_crossings(free, net, free.model(net, contact=True), opts, [])
    if not found_free.converged:
        return replace(found_free, message=f"the free piece, before it is laid on the table: {found_free.message}")
    start = laid_on_table(model, found_free.nodes, build.design.table_face)
    found = checked(solve(model.network.at(start), options=replace(
        opts, perturbation=None, max_iterations=max(opts.max_iterations, TABLE_RELAX_STEPS),
        newton_start=min(opts.newton_start, TABLE_NEWTON_START),
        max_newton_iterations=max(opts.max_newton_iterations, TABLE_NEWTON_STEPS))), "on the table")
    return replace(found, solve_ms=found.solve_ms + found_free.solve_ms,
                   iterations=found.iterations + found_free.iterations,
                   newton_iterations=found.newton_iterations + found_free.newton_iterations)


def laid_on_table(model: ShellModel, x: FloatArray, face: str) -> FloatArray:
    """The free form ``x`` turned (half a turn about the x axis, if need be) so that ``face`` is down,
    and lowered onto z = 0. The membrane lies on the first strut's side of each crossing (the contact's
    ``sign n``): 'membrane' puts that side's mean down, 'struts' up."""
    net = model.network
    _, grad = contact_gradient(x, net.contacts, net.contact_gap, net.contact_sign)
    up = float(np.mean(grad[:, 1, 2]))  # z of sign n, d gap / d x_a: towards the membrane
    out = np.array(x, dtype=float)
    if (up > 0.0) == (face == "membrane"):
        out[:, 1:] *= -1.0  # a half turn about x: the wale axis stays the wale axis
    out[:, 2] -= out[:, 2].min()
    return out


def _stable_equilibrium(res: SolveResult) -> bool:
    """An equilibrium with no negative stiffness (a tangent singular to round-off is slack knit free to hang,
    not a limit point)."""
    if not res.converged:
        return False
    return not (res.stable is False
                and (res.min_stiffness_eigenvalue is None or res.min_stiffness_eigenvalue < 0.0))


def _stands(res: SolveResult, prev: FloatArray, span: float, ends: np.ndarray) -> bool:
    """A gravity step stands: an equilibrium with no negative stiffness (a tangent singular to round-off is
    slack knit free to hang, not a limit point, which the step's failure to find a near equilibrium shows),
    its struts' ends near the last form (no snap: slack knit may fall far as it takes up its slack), and
    no strut end newly on the floor."""
    if not _stable_equilibrium(res):
        return False
    x = res.nodes
    if float(np.linalg.norm(x[ends] - prev[ends], axis=1).max(initial=0.0)) > SNAP_JUMP * span:
        return False
    return not bool(np.any((x[ends, 2] <= 1e-6) & (prev[ends, 2] > 1e-6)))


def _landed(res: SolveResult, ends: np.ndarray) -> bool:
    """The state past a limit point stands: an equilibrium with no negative stiffness and no strut end on the
    floor (a shell that snapped onto another standing branch, not into a heap)."""
    return _stable_equilibrium(res) and not bool(np.any(res.nodes[ends, 2] <= 1e-6))


def along_gravity(model: ShellModel, opts: SolverOptions, start: SolveResult | None = None) -> SolveResult:
    """The weightless form (the feet free to turn), the struts set into their sockets there, then gravity ramped
    through :data:`GRAVITY_STEPS`, continued through limit points: a step that fails is bisected to its limit
    point, and the state the load there jumps to is kept when it stands (:func:`_landed`: another equilibrium
    branch) and the ramp goes on from it; when it does not (a heap on the floor) the path ends there. The
    result's ``extra`` names the path: ``path``, ``standing_load`` (the largest multiple of the weight at which
    the path stood, 1 when it stands under its whole weight), ``snap_through_load`` (the first limit point,
    None when there was none) and ``snaps`` (each limit point passed, as [stood at, failed at]). ``start``:
    the weightless form, when already found (a resolution level's, from the coarser level's)."""
    net = model.network
    weight = net.loads
    weightless = start if start is not None else checked(
        solve(model.pinned.with_loads(np.zeros_like(weight)), options=opts), "weightless form")
    path = "weightless form, then gravity ramped by steps"
    if model.n_anchors:
        path = "weightless form with the feet free to turn, the struts set into their sockets there, then gravity " \
               "ramped by steps"
    if not weightless.converged:
        return replace(weightless, extra={**weightless.extra, "path": path, "standing_load": 0.0,
                                          "snap_through_load": None, "snaps": []})
    weightless = replace(weightless, nodes=model.seat(weightless.nodes))
    feet = np.asarray(net.fixed.all(axis=1), dtype=bool)
    feet[model.n_body:] = False  # the sockets' anchors
    span = max(float(2 * np.linalg.norm(net.nodes[feet, :2], axis=1).max(initial=0.0)), net.size() * 1e-3)
    ends = np.flatnonzero(~feet[:2 * model.n_struts])  # the struts' free ends: what a snap moves
    step_opts = replace(GRAVITY_SOLVER, perturbation=None, compute_stability=opts.compute_stability)

    last, good, snaps, collapsed = _ramp(net, weightless, span, ends, step_opts)
    extra: dict[str, Any] = {"path": path, "standing_load": 1.0 if collapsed is None else good,
                             "snap_through_load": snaps[0][1] if snaps else None, "snaps": snaps}
    if collapsed is None:
        final = last
        if snaps:
            extra["path"] = (f"{path}; snapped through at {snaps[0][1]:.3g} x its weight to another equilibrium"
                             + (f" ({len(snaps)} limit points)" if len(snaps) > 1 else "") + ", where it stands")
    else:  # past the limit point: where the whole weight takes it from the last standing form
        final = checked(solve(net.at(last.nodes), options=replace(opts, perturbation=None)),
                        "gravity x 1 past the limit point")
    if start is None:  # level 0: does the flat start under the whole weight find the same equilibrium?
        flat = np.array(net.nodes)
        flat[model.n_body:] = weightless.nodes[model.n_body:]  # the sockets as set in the weightless form
        other = checked(solve(net.at(flat), options=opts), "form-finding from the flat start")
        moved = float(np.linalg.norm(other.nodes - final.nodes, axis=1).max())
        if other.converged and moved > OTHER_EQUILIBRIUM * span:
            apex = float(other.nodes[:model.n_body, 2].max())
            extra["path"] = (f"{extra['path']}; the flat start under the whole weight finds another equilibrium "
                             f"(apex {apex:.2f} m, nodes up to {moved:.2f} m away)")
            extra["other_apex_height"] = apex
    return replace(final, extra={**final.extra, **extra})


def _ramp(net: Network, weightless: SolveResult, span: float, ends: np.ndarray, step_opts: SolverOptions
          ) -> tuple[SolveResult, float, list[list[float]], float | None]:
    """Gravity ramped from ``weightless`` through the limit points (see :func:`along_gravity`): (the last
    standing state, its multiple of the weight, the limit points passed, where it collapsed or None)."""
    weight = net.loads

    def at(x: FloatArray, factor: float, what: str) -> SolveResult:
        return checked(solve(net.at(x).with_loads(factor * weight), options=step_opts), what)

    last, good = weightless, 0.0
    snaps: list[list[float]] = []
    collapsed = None
    targets = list(GRAVITY_STEPS)
    while targets:
        factor = targets[0]
        res = at(last.nodes, factor, f"gravity x {factor:g}")
        if _stands(res, last.nodes, span, ends):
            last, good = res, factor
            targets.pop(0)
            continue
        lo, hi = good, factor
        for _ in range(LIMIT_BISECTIONS):
            mid = 0.5 * (lo + hi)
            res = at(last.nodes, mid, f"gravity x {mid:.3g}")
            if _stands(res, last.nodes, span, ends):
                last, lo = res, mid
            else:
                hi = mid
        snaps.append([lo, hi])
        jumped = at(last.nodes, hi, f"gravity x {hi:.3g} past the limit point")
        if not _landed(jumped, ends) or len(snaps) > len(GRAVITY_STEPS):
            good, collapsed = lo, hi
            break
        last, good = jumped, hi
        targets = [f for f in targets if f > hi]
    return last, good, snaps, collapsed
