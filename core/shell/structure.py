"""The structure stage: load cases on the form-found shell, the checks and the structural verdict.

Each load case is a non-linear static solve from the form-found state with the same engine
(:func:`core.engine.solver.solve`), under the design's partial factors (EN 1990 Table A1.2(B)):

- ``self_weight``: gamma_G G;
- ``wind``: G + gamma_Q W, W a quasi-static pressure on the membrane's triangles, normal to the
  deformed surface (recomputed on it until it settles), ``cp = cp_windward max(0, -n.d) -
  cp_crown max(0, n_z)`` over the outward normal n and the wind's heading d (a simple pattern
  after EN 1991-1-4 Fig. 7.12 for domes), times the peak velocity pressure and the permeability;
  self-weight at 1.0 because it is favourable against the uplift;
- ``visitor_push``: gamma_G G + gamma_Q H, H horizontal on the free membrane edge nearest the first
  opening's crown, pushing into the shell;
- ``apex_load``: gamma_G G + gamma_Q P, P down at the apex.

Checks per case: each strut as a beam-column, its compression over its design capacity min(Euler
with the sleeve's knock-down, crushing) / gamma_strut plus (crossing contact: struts that bend) its
largest bending moment over the elastic moment f W / gamma_strut, the linear interaction of
EN 1993-1-1 eq. 6.61 / AISC 360 eq. H1-1a with k = 1 on the moment, which the non-linear solve
already gives at second order; and its compression over its pocket's bearing capacity; the
crossing struts' contact forces; each knit edge's
tension per width over its strength / gamma_membrane; the slack (wrinkled) share of the membrane
area; the largest displacement over the footprint; the foot reactions (uplift, horizontal). A
case does not stand when it finds no equilibrium, when its equilibrium is unstable, when a free
node comes down onto the ground, or when a node moves farther than the footprint's diameter (blown
or pushed over). ``load_factor`` steps gravity up (1.5, 2, 3, 5 G) until the shell no longer
stands (not converged, unstable, a node on the ground, or the apex more than 10 % lower; not tried
when the self-weight case already fails): a near-mechanism fails it even when its smallest
eigenvalue is positive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.engine.elements.contacts import bundle as contacts_bundle
from core.engine.elements.contacts import contact_forces, stick_forces
from core.engine.elements.hinges import hinge_moments
from core.engine.mechanics import residual
from core.engine.network import Network
from core.engine.solver import CONTACT_SETS, SolveResult, SolverOptions, solve
from core.shell.cable_net import CableNet
from core.shell.design import Design
from core.shell.forms import checked
from core.shell.model import WRINKLED, ShellModel, edge_index, triangle_areas, triangle_zones
from core.shell.pattern import StrutPattern
from core.types import GRAVITY, FloatArray, FloatNx3

__all__ = ["CASES", "LoadCase", "Structure", "structure"]

CASES = ("self_weight", "wind", "visitor_push", "apex_load")
FOOTING_CHECKS = ("socket", "lift", "slide", "tip")
"""The footing checks: the socket's moment over its capacity, and the base's lift, sliding and tipping."""
DEMANDS = ("max_displacement", "slack_fraction", "max_strut_utilization", "max_membrane_utilization",
           "max_strut_moment", "max_contact_force", "max_friction_utilization", "max_pocket_utilization",
           "max_uplift", "max_foot_horizontal", "max_socket_moment", "max_footing_utilization",
           *(f"max_{c}_utilization" for c in FOOTING_CHECKS))
"""The demands a case reports when it stands."""
LOAD_FACTORS = (1.5, 2.0, 3.0, 5.0)
"""Gravity multiples tried for the load factor, in order."""
APEX_DROP_LIMIT = 0.1
"""Share of the apex height the apex may drop under a gravity multiple and still count as standing."""
WIND_PASSES = 6
"""Most re-computations of the follower wind pressure on the deformed surface."""
WIND_SETTLED = 1e-3
"""Relative change of the wind loads between passes that counts as settled."""
CASE_SOLVER = SolverOptions(tolerance=1e-9, newton_start=1.0, max_newton_iterations=40, contact_sets=CONTACT_SETS)
"""From an equilibrium, Newton goes first; relaxation only if a polish fails. Budgets in steps; a case that
reaches the solver's wall-clock safety cap ends the evaluation as ``timeout`` (:class:`TimedOut`)."""


@dataclass(frozen=True, eq=False)
class LoadCase:
    """One load case's outcome (SI: m, N)."""

    name: str
    status: str
    message: str
    stands: bool
    nodes: FloatNx3
    forces: FloatArray
    reactions: FloatArray
    """(F, 3) support reactions at the feet, N (z up)."""
    strut_utilization: FloatArray
    membrane_utilization: FloatArray
    pocket_utilization: FloatArray
    max_displacement: float
    slack_fraction: float
    why: str = ""
    strut_moment: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(S,) each strut's largest bending moment, N m (0 without crossing contact)."""
    contact_force: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(C,) the crossing struts' contact forces, N."""
    friction_utilization: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(C,) each stuck crossing's tangential force over Coulomb's ``mu N`` (``crossing_friction_coefficient``)."""
    socket_moment: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(F,) each socket's moment, N m (none for pinned feet)."""
    footing: dict[str, FloatArray] = field(default_factory=dict)
    """Each footing check's utilization per foot (:data:`FOOTING_CHECKS`; a check that does not apply, none)."""
    applied: FloatArray | None = None
    """The nodal loads of the case's last solve (the wind's follower pressure), N."""
    standing_level: float = 1.0
    """A case that does not stand: the largest share of its load beyond G at which the shell still stood
    (bisected; 0 when none, 1 for a case that stands)."""
    at_last_standing: dict[str, float] | None = None
    """...and the demands there (None when no share stood)."""

    def summary(self) -> dict[str, Any]:
        """The case's outcome; its demands only when it stands (a state that collapsed, overturned or is
        unstable is no state a builder designs for: its demands are None, and the last level at which it
        stood is reported with the demands there)."""
        if not self.stands:
            return {"status": self.status, "stands": False, "why": self.why, **{key: None for key in DEMANDS},
                    "last_standing_level": self.standing_level, "demands_at_last_standing": self.at_last_standing}
        return {"status": self.status, "stands": True, "why": self.why, **self.demands()}

    def demands(self) -> dict[str, float]:
        """The state's demands (utilizations, moments, forces N, displacement m, slack share)."""
        return {
            "max_displacement": self.max_displacement, "slack_fraction": self.slack_fraction,
            "max_strut_utilization": _max(self.strut_utilization),
            "max_membrane_utilization": _max(self.membrane_utilization),
            "max_strut_moment": _max(self.strut_moment),
            "max_contact_force": _max(self.contact_force),
            "max_friction_utilization": _max(self.friction_utilization),
            "max_pocket_utilization": _max(self.pocket_utilization),
            "max_uplift": float(max(0.0, -self.reactions[:, 2].min(initial=0.0))),
            "max_foot_horizontal": float(np.hypot(self.reactions[:, 0], self.reactions[:, 1]).max(initial=0.0)),
            "max_socket_moment": _max(self.socket_moment),
            **{f"max_{c}_utilization": _max(self.footing.get(c, np.zeros(0))) for c in FOOTING_CHECKS},
            "max_footing_utilization": max((_max(v) for v in self.footing.values()), default=0.0),
        }


@dataclass(frozen=True, eq=False)
class Structure:
    cases: list[LoadCase]
    metrics: dict[str, Any] = field(default_factory=dict)
    reasons: list[str] = field(default_factory=list)

    def strut_utilization(self) -> FloatArray:
        """Each strut's largest utilization (buckling or crushing) over the load cases."""
        return np.max([c.strut_utilization for c in self.cases], axis=0)


def _max(a: FloatArray) -> float:
    return float(a.max()) if a.size else 0.0


class _Checks:
    """The per-member capacities of one shell, worked out once for all its cases."""

    def __init__(self, design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel) -> None:
        self.design, self.pattern, self.net, self.model = design, pattern, net, model
        section, safety = design.strut_section, design.safety
        length = pattern.physical_length
        self.strut_capacity = np.minimum(section.euler_load(length), section.crushing_load) / safety.strut
        self.moment_capacity = section.elastic_moment / safety.strut
        footing = design.footing
        self.socket_capacity = footing.moment_capacity(section) / safety.strut
        pocket = design.pocket_yarn.plied()
        self.pocket_capacity = design.machine.pocket_width * min(pocket.strength_wale, pocket.strength_course) \
            / safety.pocket
        self.physical = model.width is not None or model.triangles
        if model.triangles:
            self.membrane_capacity = np.zeros(0)  # per triangle, by its principal direction (see case)
            knits, zone = design.knits(), triangle_zones(net, design)
            self.tri_strength = (np.array([k.strength_wale for k in knits])[zone],
                                 np.array([k.strength_course for k in knits])[zone])
        elif self.physical:
            assert model.width is not None and model.wale_angle is not None
            phi = model.wale_angle
            knit = design.knit.plied()
            strength = knit.strength_wale * np.cos(phi) ** 2 + knit.strength_course * np.sin(phi) ** 2
            self.membrane_capacity = model.width * strength / safety.membrane
        else:
            self.membrane_capacity = np.zeros(0)
        # triangles -> cable members, for the slack share
        tri = net.triangles
        cables = model.network.edges[model.cables]
        self.tri_members = (np.zeros((len(tri), 3), np.int64) if model.triangles else
                            np.stack([edge_index(cables, tri[:, [a, b]]) for a, b in ((0, 1), (1, 2), (2, 0))],
                                     axis=1))
        self.tri_area = triangle_areas(net.nodes, tri)

    def footings(self, net: Network, x: FloatNx3, moment: FloatArray
                 ) -> tuple[FloatArray, FloatArray, dict[str, FloatArray]]:
        """(the foot reactions (F, 3) N, the sockets' moments (F,) N m, each footing check's utilizations) at
        ``x``; the sockets' moments also raise their struts' ``moment``."""
        model = self.model
        r, _, _ = residual(net, x)
        feet = self.pattern.feet
        reactions = -r[feet]
        footing: dict[str, FloatArray] = {}
        socket = np.zeros(0)
        if model.n_anchors:  # the anchor carries the socket's couple: the base gives the foot both
            reactions = reactions - r[model.n_body:]
            socket = model.socket_moments(x)
            np.maximum.at(moment, self.pattern.strut_of(feet), socket)
            footing["socket"] = socket / self.socket_capacity
        footing.update({k: v for k, v in self.design.footing.base_checks(
            reactions, socket if len(socket) else np.zeros(len(feet)), GRAVITY).items() if len(v)})
        return reactions, socket, footing

    def case(self, name: str, net: Network, form: FloatNx3, result: SolveResult, why: str = "") -> LoadCase:
        model = self.model
        x, f = result.nodes, result.forces
        comp = np.maximum(-model.strut_forces(f), 0.0)
        cables = f[model.cables]
        moment = np.zeros(model.n_struts)
        bent = len(net.hinges) - model.n_anchors  # the struts' own hinges (crossing contact), then the sockets'
        if bent:
            np.maximum.at(moment, model.segment_strut,
                          hinge_moments(x, net.hinges[:bent], net.hinge_stiffness[:bent]))
        held = result.extra.get("contacts_held")  # the contacts the case's active set held (and so stuck)
        contact, friction = contact_demands(net if held is None else net.with_held_contacts(held), x,
                                            self.design.crossing_friction_coefficient)
        if model.triangles:
            sigma, _, phi = model.membrane_tension(x)
            safety = self.design.safety
            wale, course = self.tri_strength
            strength = wale * np.cos(phi) ** 2 + course * np.sin(phi) ** 2
            tri_slack = sigma[:, 1] <= WRINKLED * np.maximum(sigma[:, 0], 0.0)
            membrane_t = sigma[:, 0] / (strength / safety.membrane)
        else:
            slack = cables <= 0.0
            on = self.tri_members >= 0
            tri_slack = np.any(on & slack[np.where(on, self.tri_members, 0)], axis=1)
        area = float(self.tri_area.sum())
        slack_fraction = float(self.tri_area[tri_slack].sum() / area) if area > 0 else 0.0
        feet = self.pattern.feet
        reactions, socket, footing = self.footings(net, x, moment)
        free = np.ones(len(x), dtype=bool)
        free[feet] = False
        free[model.n_body:] = False
        grounded = free & (x[:, 2] <= 1e-6) & (form[:, 2] > 1e-6)
        stands = result.converged and bool(result.stable)
        if not why:
            if not result.converged:
                why = result.message
            elif not result.stable:
                why = f"unstable equilibrium (smallest eigenvalue {result.min_stiffness_eigenvalue:.3g} N/m)"
            elif grounded.any():
                why = f"collapsed: node {int(np.flatnonzero(grounded)[0])} came down onto the ground"
        if grounded.any():
            stands = False
        moved = float(np.linalg.norm(x - form, axis=1).max())
        span = float(2 * np.linalg.norm(form[feet, :2], axis=1).max(initial=0.0))
        if stands and span > 0 and moved > span:
            stands = False  # an equilibrium, but one the shell reaches only by being blown or pushed over
            why = why or f"overturned: a node moved {moved:.2f} m, more than the footprint ({span:.2f} m)"
        cap = self.membrane_capacity
        if model.triangles:
            membrane = membrane_t
        else:
            membrane = np.where(cap > 0, cables / np.where(cap > 0, cap, 1.0), 0.0) if self.physical else np.zeros(0)
        return LoadCase(
            name=name, status=result.status.value, message=result.message, stands=stands, nodes=x, forces=f,
            reactions=reactions, strut_utilization=comp / self.strut_capacity + moment / self.moment_capacity,
            strut_moment=moment, contact_force=contact, friction_utilization=friction, socket_moment=socket,
            footing=footing,
            membrane_utilization=np.maximum(membrane, 0.0), pocket_utilization=comp / self.pocket_capacity,
            max_displacement=moved, slack_fraction=slack_fraction,
            why=why)


def wind_loads(x: FloatNx3, triangles: np.ndarray, design: Design) -> FloatNx3:
    """Nodal wind forces (N, before the partial factor) on the deformed membrane ``x``."""
    w = design.loads
    a, b, c = x[triangles[:, 0]], x[triangles[:, 1]], x[triangles[:, 2]]
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    normal = cross / np.where(area2 > 0, area2, 1.0)[:, None]
    centre = (a + b + c) / 3
    axis = np.array([x[:, 0].mean(), x[:, 1].mean(), 0.0])
    outward = np.einsum("ij,ij->i", normal, centre - axis) >= 0
    normal[~outward] *= -1.0
    heading = math.radians(w.wind_direction)
    d = np.array([math.cos(heading), math.sin(heading), 0.0])
    cp = w.cp_windward * np.maximum(0.0, -(normal @ d)) - w.cp_crown * np.maximum(0.0, normal[:, 2])
    force = -(cp * w.wind_pressure * w.permeability * 0.5 * area2)[:, None] * normal
    out = np.zeros_like(x)
    for k in range(3):
        np.add.at(out, triangles[:, k], force / 3)
    return out


def _push_node(x: FloatNx3, pattern: StrutPattern, net: CableNet) -> tuple[int, FloatArray]:
    """The free membrane-edge node nearest the first opening's bisector, and the push direction."""
    n_petals = len(pattern.axes)
    theta = math.atan2(pattern.axes[0][1], pattern.axes[0][0]) + math.pi / n_petals
    edges = np.sort(np.vstack([net.triangles[:, [0, 1]], net.triangles[:, [1, 2]], net.triangles[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    boundary = np.unique(uniq[count == 1])
    free = np.setdiff1d(boundary, pattern.feet)
    azimuth = np.arctan2(x[free, 1], x[free, 0])
    gap = np.abs(np.angle(np.exp(1j * (azimuth - theta))))
    node = int(free[np.argmin(gap - 1e-3 * x[free, 2])])
    inward = -np.array([math.cos(theta), math.sin(theta), 0.0])
    return node, inward


def structure(design: Design, pattern: StrutPattern, net: CableNet, model: ShellModel, form: SolveResult,
              solver: SolverOptions = CASE_SOLVER) -> Structure:
    """The load cases, the checks and the verdict of a form-found shell (see the module)."""
    checks = _Checks(design, pattern, net, model)
    base = model.network.at(form.nodes)
    x0 = form.nodes
    mass = model.node_mass if model.node_mass is not None else np.zeros(len(x0))
    weight = np.zeros_like(x0)
    weight[:, 2] = -GRAVITY * mass
    fixed_free = model.network.free
    g, q = design.safety.permanent, design.safety.variable
    cases: list[LoadCase] = []

    def run(name: str, loads: FloatNx3) -> LoadCase:
        net_case = base.with_loads(np.where(fixed_free, loads, 0.0))
        case = checks.case(name, net_case, x0, checked(solve(net_case, options=solver), f"load case {name}"))
        return case if case.stands else _last_standing(checks, case, base, x0, weight, loads, solver)

    cases.append(run("self_weight", g * weight))
    wind = _wind_case(checks, base, x0, weight, q, net.triangles, design, solver)
    assert wind.applied is not None
    cases.append(wind if wind.stands else _last_standing(checks, wind, base, x0, weight, wind.applied, solver))
    node, inward = _push_node(x0, pattern, net)
    push = g * weight
    push[node] += q * design.loads.visitor_push * inward
    cases.append(run("visitor_push", push))
    apex = g * weight
    apex[int(np.argmax(x0[:, 2]))] += np.array([0.0, 0.0, -q * design.loads.apex_load])
    cases.append(run("apex_load", apex))
    return _verdict(design, checks, cases, base, weight, form, solver)


def _wind_case(checks: _Checks, base: Network, x0: FloatNx3, weight: FloatNx3, q: float, triangles: np.ndarray,
               design: Design, solver: SolverOptions) -> LoadCase:
    """G + gamma_Q W with the pressure following the deformed surface (fixed-point passes)."""
    x = x0
    prev = None
    result = None
    net_case = base
    for _ in range(WIND_PASSES):
        wind = wind_loads(x, triangles, design)
        if prev is not None and np.abs(wind - prev).max() <= WIND_SETTLED * max(np.abs(wind).max(), 1e-300):
            break
        prev = wind
        net_case = base.at(x).with_loads(np.where(base.free, weight + q * wind, 0.0))
        result = checked(solve(net_case, options=solver), "load case wind")
        if not result.converged:
            break
        x = result.nodes
    assert result is not None
    return replace(checks.case("wind", net_case, x0, result), applied=net_case.loads)


CASE_BISECTIONS = 4
"""Bisections of a load case that does not stand: its last standing level to a sixteenth of the case."""


def _last_standing(checks: _Checks, failed: LoadCase, base: Network, x0: FloatNx3, weight: FloatNx3,
                   loads: FloatNx3, solver: SolverOptions) -> LoadCase:
    """``failed`` with the last level of its load at which the shell still stood, by bisection on
    ``G + level (case - G)`` from the form (level 0, which stands under G), and the demands there."""
    lo, hi, best = 0.0, 1.0, None
    for _ in range(CASE_BISECTIONS):
        mid = 0.5 * (lo + hi)
        trial = weight + mid * (loads - weight)
        net_case = base.with_loads(np.where(base.free, trial, 0.0))
        case = checks.case(failed.name, net_case, x0, checked(solve(net_case, options=solver),
                                                                f"load case {failed.name} x {mid:.3g}"))
        if case.stands:
            lo, best = mid, case
        else:
            hi = mid
    return replace(failed, standing_level=lo, at_last_standing=None if best is None else best.demands())


def _verdict(design: Design, checks: _Checks, cases: list[LoadCase], base: Network, weight: FloatNx3,
             form: SolveResult, solver: SolverOptions) -> Structure:
    apex0 = float(form.nodes[:, 2].max())
    # the largest gravity multiple the shell stands under: 0 when gamma_G G already fails (a shell that does
    # not stand under it does not under more: the steps are skipped)
    load_factor = design.safety.permanent if cases[0].stands else 0.0
    for factor in LOAD_FACTORS if cases[0].stands else ():
        res = checked(solve(base.with_loads(np.where(base.free, factor * weight, 0.0)), options=solver),
                      f"gravity x {factor:g}")
        case = checks.case("gravity", base, form.nodes, res)
        drop = apex0 - float(res.nodes[:, 2].max())
        if not case.stands or drop > APEX_DROP_LIMIT * apex0:
            break
        load_factor = factor
    sag = 0.0
    if design.weighted:
        res = checked(solve(base.with_loads(np.zeros_like(weight)), options=solver), "weight taken off")
        sag = float(res.nodes[:, 2].max()) - apex0 if res.converged else math.nan
    summaries = {c.name: c.summary() for c in cases}
    span = max(float(2 * np.linalg.norm(form.nodes[checks.pattern.feet, :2], axis=1).max(initial=0.0)), 1e-9)

    standing = [sm for sm in summaries.values() if sm["stands"]]

    def worst(key: str) -> float | None:
        """The largest demand over the cases that stand; None when none does."""
        return max((float(sm[key]) for sm in standing), default=None)

    metrics: dict[str, Any] = {
        "max_strut_utilization": worst("max_strut_utilization"),
        "max_membrane_utilization": worst("max_membrane_utilization"),
        "max_pocket_utilization": worst("max_pocket_utilization"),
        "max_strut_moment": worst("max_strut_moment"),
        "max_contact_force": worst("max_contact_force"),
        "max_friction_utilization": worst("max_friction_utilization"),
        "max_displacement": worst("max_displacement"),
        "max_uplift": worst("max_uplift"),
        "max_foot_horizontal": worst("max_foot_horizontal"),
        "max_socket_moment": worst("max_socket_moment"),
        "max_footing_utilization": worst("max_footing_utilization"),
        **{f"max_{c}_utilization": worst(f"max_{c}_utilization") for c in FOOTING_CHECKS},
        "slack_fraction": worst("slack_fraction"),
        "load_cases_converged": all(c.status == "converged" for c in cases),
        "load_factor": load_factor,
        "sag_self_weight": sag,
        "load_cases": summaries,
    }
    reasons = _reasons(design, cases, summaries, metrics, span, load_factor, bool(standing))
    # the linear sketch model's springs are abstract: its demands are reported, but it makes no verdict
    metrics["structurally_sound"] = not reasons if design.membrane_model == "physical" else None
    return Structure(cases=cases, metrics=metrics, reasons=reasons)


def contact_demands(net: Network, x: FloatNx3, mu: float) -> tuple[FloatArray, FloatArray]:
    """(each crossing's normal force N, each stuck crossing's tangential force over Coulomb's ``mu N``) at ``x``."""
    if not len(net.contacts):
        return np.zeros(0), np.zeros(0)
    contact = np.maximum(contact_forces(x, net.contacts, net.contact_gap, net.contact_sign, net.contact_stiffness,
                                        net.contact_held)[1], 0.0)
    tangential = stick_forces(x, contacts_bundle(net))[1]
    mu_n = mu * contact
    return contact, np.where(tangential > 0.0, tangential / np.where(mu_n > 0.0, mu_n, 1e-300), 0.0)


def _reasons(design: Design, cases: list[LoadCase], summaries: dict[str, Any], metrics: dict[str, Any],
             span: float, load_factor: float, any_standing: bool) -> list[str]:
    """Why the shell is not structurally sound (empty when it is)."""
    reasons = [f"load case {c.name}: {c.why or 'does not stand'}" for c in cases if not c.stands]
    if design.membrane_model != "physical":
        reasons.append("membrane_model 'linear': abstract stiffnesses give no physical forces, no structural verdict")
    if not design.weighted:
        reasons.append("self_weight off: the form was found without the weight it must carry")
    if not any_standing:
        reasons.append("no load case stands: no demand is reported (they would come from collapsed states)")
    for key, label in (("max_strut_utilization", "strut buckling, crushing or bending"),
                       ("max_pocket_utilization", "pocket bearing"),
                       ("max_membrane_utilization", "knit tension"),
                       ("max_friction_utilization", "a stuck crossing would slip (Coulomb)"),
                       ("max_socket_utilization", "socket moment"),
                       ("max_lift_utilization", "a base lifts"),
                       ("max_slide_utilization", "a base slides"),
                       ("max_tip_utilization", "a base tips over")):
        if metrics[key] is not None and metrics[key] > 1.0:
            worst_case = max((n for n in summaries if summaries[n]["stands"]),
                             key=lambda name, k=key: float(summaries[name][k]))  # type: ignore[misc]
            reasons.append(f"{label}: utilization {metrics[key]:.2f} > 1 (load case {worst_case})")
    if metrics["slack_fraction"] is not None and metrics["slack_fraction"] > design.max_slack_fraction:
        reasons.append(f"slack membrane: {metrics['slack_fraction']:.0%} of the area > max_slack_fraction "
                       f"{design.max_slack_fraction:.0%}")
    if metrics["max_displacement"] is not None and metrics["max_displacement"] > design.max_displacement_ratio * span:
        reasons.append(f"too soft: largest displacement {metrics['max_displacement']:.3f} m > "
                       f"max_displacement_ratio {design.max_displacement_ratio:g} x footprint {span:.2f} m")
    if load_factor < design.min_load_factor:
        under = f" (not even under {design.safety.permanent:g} x)" if load_factor == 0.0 else ""
        reasons.append(f"near-mechanism: stands under {load_factor:g} x self-weight{under}, less than min_load_factor "
                       f"{design.min_load_factor:g}")
    return reasons
