"""The score card: every metric an evaluation reports, with its type, unit, stage and direction.

This registry is the one owner of the metric names. The store's columns, the API's response models
and filters, the CLI's tables, the CSV and Parquet columns, the error-estimate list, the campaigns'
fabrication-only objectives and the dashboard's axes are all derived from :data:`METRICS`
(``tests/unit/test_scorecard.py`` pins them together). Adding a metric: one :class:`Metric` here (and,
for a column, a migration and the ORM column: docs/contributing.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, TypedDict

__all__ = ["COLUMNS", "ERROR_METRICS", "METRICS", "Metric", "Metrics", "by_name", "form_metric_names",
           "metrics_of_stage"]

Stage = Literal["pattern", "fabrication", "form", "structure"]
Kind = Literal["bool", "int", "float", "str", "list", "dict"]


@dataclass(frozen=True)
class Metric:
    name: str
    kind: Kind
    unit: str
    """SI unit ("" when dimensionless or not a quantity)."""
    description: str
    stage: Stage
    """The first stage that computes it (``core.shell.evaluation.Compute``)."""
    better: Literal["higher", "lower"] | None = None
    """Which way is better, where one is (for plots and objectives)."""
    column: bool = False
    """Stored as a catalog column: filterable and sortable."""
    error: bool = False
    """A resolution level estimates its discretization error (``<name>_error``)."""

    @property
    def python_type(self) -> type:
        return {"bool": bool, "int": int, "float": float, "str": str, "list": list, "dict": dict}[self.kind]


def _m(name: str, kind: Kind, unit: str, stage: Stage, description: str, better: Literal["higher", "lower"] | None
       = None, *, column: bool = False, error: bool = False) -> Metric:
    return Metric(name, kind, unit, description, stage, better, column, error)


METRICS: tuple[Metric, ...] = (
    # pattern
    _m("n_struts", "int", "", "pattern", "struts in the pattern", column=True),
    _m("n_feet", "int", "", "pattern", "strut ends pinned on the ground", column=True),
    _m("stage", "str", "", "pattern", "the last stage computed: pattern, fabrication, form or structure",
       column=True),
    # fabrication
    _m("petal_width", "float", "m", "fabrication", "widest knit piece across the bed", "lower", column=True),
    _m("max_pockets_per_course", "int", "", "fabrication",
       "most pockets a course crosses, with each pocket's reinforcement (the carriers busy at once)", "lower",
       column=True),
    _m("pocket_intersections", "int", "", "fabrication", "pockets crossing each other (the paper's Fig. 6)",
       "lower", column=True),
    _m("n_knit_sections", "int", "", "fabrication", "knit sections the membrane is made in", "lower", column=True),
    _m("pocket_overlaps", "int", "", "fabrication", "pairs of pockets closer than pocket_clearance", "lower",
       column=True),
    _m("fabricable", "bool", "", "fabrication", "the knitting checks pass", column=True),
    # form
    _m("apex_height", "float", "m", "form", "highest node above the ground", "higher", column=True, error=True),
    _m("min_opening_height", "float", "m", "form", "the lowest opening's clear height", "higher", column=True,
       error=True),
    _m("footprint_diameter", "float", "m", "form", "twice the largest foot radius", column=True, error=True),
    _m("overhang_diameter", "float", "m", "form", "twice the largest radius of any node", column=True, error=True),
    _m("opening_heights", "list", "m", "form", "clear height of each opening, free edges sagging"),
    _m("opening_widths", "list", "m", "form", "distance between the nearest feet of neighbouring petals"),
    _m("opening_clear_widths", "list", "m", "form", "each opening's free span at head_height"),
    _m("min_opening_clear_width", "float", "m", "form", "the narrowest free span at head_height", "higher",
       column=True),
    _m("max_free_edge_sag", "float", "m", "form", "deepest sag of a free knit edge"),
    _m("curvature_wale", "float", "1/m", "form", "chord-and-height arc curvature of the arch along a petal",
       column=True, error=True),
    _m("curvature_course", "float", "1/m", "form",
       "chord-and-height arc curvature across a petal's middle row, signed: positive convex to the outside "
       "(a dome's), negative concave (a bowl's)",
       column=True, error=True),
    _m("apex_curvature_max", "float", "1/m", "form", "larger principal curvature of a quadratic at the apex"),
    _m("apex_curvature_min", "float", "1/m", "form", "smaller principal curvature of a quadratic at the apex"),
    _m("max_strut_compression", "float", "N", "form", "largest strut compression in the found form", "lower",
       column=True, error=True),
    _m("max_cable_tension", "float", "N", "form", "largest cable (knit strip) tension in the found form", "lower",
       column=True),
    _m("membrane_area", "float", "m^2", "form", "flat area of the membrane", column=True),
    _m("above_ground", "bool", "", "form",
       "no free node under z = 0 and, on feet, none resting on the floor (a piece on a table may rest there)",
       column=True),
    _m("on_floor", "int", "", "form", "free nodes resting on the floor (z <= 1 mm)", "lower"),
    _m("form_path", "str", "", "form", "how the form was found (which equilibrium: the path taken to it)"),
    _m("standing_load", "float", "", "form",
       "physical shell on its feet: the largest multiple of its weight it stood under along the gravity path "
       "(1: the whole weight)", "higher"),
    _m("snap_through_load", "float", "", "form",
       "the multiple of its weight at which the gravity path first passed a limit point (to a sixteenth of a "
       "step; the shell snapped through, onto another branch that stands or into a collapse: standing_load "
       "says which); none when it passed none", "higher"),
    _m("dead_load", "float", "N", "form", "the shell's weight: tubes, sleeves, end caps, body and pocket yarn"),
    _m("dead_load_parts", "dict", "kg", "form", "the dead load's parts (kg) and the knitted area (m^2)"),
    _m("membrane_nodes", "int", "", "form", "nodes of the membrane's mesh", column=True),
    _m("membrane_resolution", "float", "m", "form", "target edge length of the membrane's mesh (none: level 0)",
       column=True),
    _m("max_knit_tension", "float", "N/m", "form", "largest knit tension per width (physical model)", "lower",
       column=True, error=True),
    _m("converged", "bool", "", "form", "the form-finding reached its tolerance", column=True),
    _m("status", "str", "", "form",
       "how the form-finding ended: converged, max_iterations, diverged, mechanism, invalid_input or timeout",
       column=True),
    _m("residual_rel", "float", "", "form", "relative residual of the found form", "lower", column=True),
    _m("solve_ms", "float", "ms", "form", "wall time of the form-finding (informative: hosts differ)", "lower",
       column=True),
    _m("stable", "bool", "", "form", "the smallest tangent stiffness eigenvalue is positive", column=True),
    _m("min_stiffness_eigenvalue", "float", "N/m", "form", "smallest eigenvalue of the tangent stiffness",
       "higher", column=True),
    _m("apex_height_error", "float", "m", "form", "Richardson estimate of apex_height's discretization error",
       "lower", column=True),
    _m("min_opening_height_error", "float", "m", "form",
       "Richardson estimate of min_opening_height's discretization error", "lower", column=True),
    _m("max_knit_tension_error", "float", "N/m", "form",
       "Richardson estimate of max_knit_tension's discretization error", "lower", column=True),
    _m("resolution_orders", "dict", "", "form", "observed order of convergence of each error metric"),
    _m("resolution_levels", "list", "", "form", "every level the form was found through, coarsest first"),
    # structure
    _m("structurally_sound", "bool", "", "structure", "every load case stands and every check passes",
       column=True),
    _m("load_cases_converged", "bool", "", "structure", "every load case found an equilibrium", column=True),
    _m("max_strut_utilization", "float", "", "structure",
       "largest strut demand over design capacity (buckling, crushing, bending)", "lower", column=True),
    _m("max_membrane_utilization", "float", "", "structure", "largest knit tension over design strength",
       "lower", column=True),
    _m("max_pocket_utilization", "float", "", "structure", "largest pocket bearing demand over capacity", "lower",
       column=True),
    _m("max_strut_moment", "float", "N m", "structure", "largest bending moment in a strut", "lower"),
    _m("max_contact_force", "float", "N", "structure", "largest force between crossing struts", "lower"),
    _m("max_friction_utilization", "float", "", "structure",
       "largest tangential force of a stuck crossing over Coulomb's mu N", "lower"),
    _m("max_displacement", "float", "m", "structure", "largest displacement under a load case", "lower",
       column=True),
    _m("max_uplift", "float", "N", "structure", "largest upward foot reaction", "lower", column=True),
    _m("max_foot_horizontal", "float", "N", "structure", "largest horizontal foot reaction", "lower", column=True),
    _m("max_socket_moment", "float", "N m", "structure", "largest moment a foot's socket holds", "lower"),
    _m("max_footing_utilization", "float", "", "structure",
       "largest footing demand over capacity: a socket's moment, a base's lift, sliding or tipping", "lower",
       column=True),
    _m("max_socket_utilization", "float", "", "structure", "largest socket moment over its design capacity",
       "lower"),
    _m("max_lift_utilization", "float", "", "structure", "largest foot uplift over its base's weight", "lower"),
    _m("max_slide_utilization", "float", "", "structure",
       "largest horizontal foot force over its base's friction", "lower"),
    _m("max_tip_utilization", "float", "", "structure",
       "largest overturning moment on a base over its restoring moment", "lower"),
    _m("slack_fraction", "float", "", "structure", "share of the membrane area that is slack (wrinkled)", "lower",
       column=True),
    _m("load_factor", "float", "", "structure", "largest multiple of gravity the shell stands under", "higher",
       column=True),
    _m("sag_self_weight", "float", "m", "structure", "how far the apex rises when the weight is taken off",
       column=True),
    _m("load_cases", "dict", "", "structure", "each load case's summary"),
    # the verdict
    _m("verdict", "str", "", "pattern",
       "'feasible': the shell would stand and can be made (the physical model's structure stage ran and every "
       "check passes); 'form only': the shape and the knitting pass but no structural verdict was made (the "
       "linear sketch model, or a form-stage evaluation); 'layout only': the layout and knitting checks pass "
       "(pattern and fabrication stages); 'infeasible': a check fails, the reasons say which", column=True),
    _m("feasible", "bool", "", "pattern",
       "the verdict is 'feasible': the shell would stand and can be made (never from the linear sketch model "
       "or a form-stage evaluation: those are 'form only')", column=True),
)
"""Every metric, in the order the CLI prints them."""

_BY_NAME = {m.name: m for m in METRICS}
COLUMNS: dict[str, type] = {m.name: m.python_type for m in METRICS if m.column}
"""Metrics stored as catalog columns (filterable, sortable), by name, with their Python type."""
ERROR_METRICS: tuple[str, ...] = tuple(m.name for m in METRICS if m.error)
"""The metrics a resolution level reports a discretization error for (``<name>_error``)."""


def by_name(name: str) -> Metric:
    """The metric called ``name``; KeyError names the known ones."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown metric {name!r}; metrics: {', '.join(sorted(_BY_NAME))}") from None


def metrics_of_stage(*stages: Stage) -> tuple[str, ...]:
    """The names of the metrics first computed at one of ``stages``, in order."""
    return tuple(m.name for m in METRICS if m.stage in stages)


def form_metric_names() -> tuple[str, ...]:
    """Metrics computed from a found form (the form and structure stages) but the solve's own record."""
    keep = {"status", "converged", "solve_ms"}
    return tuple(n for n in metrics_of_stage("form", "structure") if n not in keep)


class Metrics(TypedDict, total=False):
    """An evaluation's metrics (see :data:`METRICS` for units and meanings); every key optional, as
    a stage computes its own."""

    n_struts: int
    n_feet: int
    stage: str
    petal_width: float
    max_pockets_per_course: int
    pocket_intersections: int
    n_knit_sections: int
    pocket_overlaps: int
    fabricable: bool
    apex_height: float
    footprint_diameter: float
    overhang_diameter: float
    opening_heights: list[float]
    min_opening_height: float
    opening_widths: list[float]
    opening_clear_widths: list[float]
    min_opening_clear_width: float
    max_free_edge_sag: float
    curvature_wale: float
    curvature_course: float
    apex_curvature_max: float
    apex_curvature_min: float
    max_strut_compression: float
    max_cable_tension: float
    membrane_area: float
    above_ground: bool
    on_floor: int
    form_path: str
    standing_load: float
    snap_through_load: float | None
    dead_load: float
    dead_load_parts: dict[str, float]
    membrane_nodes: int
    membrane_resolution: float | None
    max_knit_tension: float
    converged: bool
    status: str
    residual_rel: float
    solve_ms: float
    stable: bool | None
    min_stiffness_eigenvalue: float | None
    apex_height_error: float
    min_opening_height_error: float
    max_knit_tension_error: float
    resolution_orders: dict[str, float]
    resolution_levels: list[dict[str, Any]]
    structurally_sound: bool
    load_cases_converged: bool
    max_strut_utilization: float
    max_membrane_utilization: float
    max_pocket_utilization: float
    max_strut_moment: float
    max_contact_force: float
    max_friction_utilization: float
    max_displacement: float
    max_uplift: float
    max_foot_horizontal: float
    max_socket_moment: float
    max_footing_utilization: float
    max_socket_utilization: float
    max_lift_utilization: float
    max_slide_utilization: float
    max_tip_utilization: float
    slack_fraction: float
    load_factor: float
    sag_self_weight: float
    load_cases: dict[str, Any]
    verdict: str
    feasible: bool
