"""Campaign specs and how an evaluation is scored (the seed's Opossum step, paper Sec. 2.2). Pure.

A spec names the base design, the variables (design parameters with bounds; integer fields stay
integers), the objective, constraints, a budget, a seed, how many evaluations may be in flight,
and the method (``rbfopt``, or the baselines ``random`` and ``lhs``). The value RBFOpt minimizes:

- ``"paper"``: ``pocket_intersections + 100 * max(0, petal_width - bed_width)`` (the paper's
  criterion; a centimetre of width over the bed weighs one intersection). Target: 0.
- ``{"minimize": M}``, ``{"maximize": M}`` (the negated metric), ``{"weights": {M: w, ...}}``
  (sum of w * metric; negative weights maximize).
- ``{"tchebycheff": {M: "min" | "max", ...}, "ideal": {M: z}, "scale": {M: s}, "weights": {M: w},
  "rho": 0.05}``: augmented Tchebycheff scalarization, ``max_i w_i d_i + rho * sum_i w_i d_i``
  with ``d_i`` the distance of metric i from its ideal on the wrong side, over its scale.

Penalties: each violated constraint adds ``PENALTY * (1 + |violation| / max(1, |threshold|))``
(a boolean constraint, or a text one such as ``"verdict": ["in", ["feasible", "form only"]]``, counts as a
violation of 1); an evaluation that yields no value (the point
is not a valid design, or the metric is missing because form-finding failed) scores ``FAILED``.
Both are finite so the radial basis model stays well conditioned; RBFOpt's own clipping of large
values (``dynamism_clipping``) keeps them from flattening the model.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_validator

from core.shell.design import Design
from core.shell.materials import Footing, KnitMaterial, KnitZone, StrutSection
from core.shell.scorecard import by_name, metrics_of_stage

__all__ = [
    "DEFAULT_VARIABLES", "FABRICATION_METRICS", "FAILED", "PENALTY", "CampaignSpec", "apply_point", "bounds_of",
    "as_shown", "default_ranges", "default_variables", "invalid_score", "needs_form", "objective_label",
    "objective_metrics", "point_of", "score",
]

PENALTY = 100.0
FAILED = 1000.0
DEFAULT_VARIABLES = ("row_spacing", "column_spacing", "column_offset", "stagger", "cross_angle",
                     "course_strut_length", "wale_strut_lengths[]")
"""The paper's sliders: the pattern's geometric parameters, spacing, angle and strut lengths; ``[]``
stands for every entry of the base design's tuple (``wale_strut_lengths[0]``, ``[1]``, ...)."""
INDEXED = re.compile(r"^([a-z_]+)\[(\d+)\]$")
"""A variable that is one entry of a tuple parameter: ``wale_strut_lengths[1]``."""
DOTTED = re.compile(r"^([a-z_]+)\.([a-z_]+)$")
"""A variable that is a field of a nested part of the design: ``footing.base_mass``,
``strut_section.outer_diameter`` (the parts in :data:`NESTED`)."""
NESTED: dict[str, type[BaseModel]] = {"footing": Footing, "knit": KnitMaterial, "strut_section": StrutSection}
"""The nested parts of a design whose numeric fields a campaign may vary."""
ZONED = re.compile(r"^knit_zones\[(\d+)\]\.([a-z_]+)(?:\.([a-z_]+))?$")
"""A variable that is a field of one knit zone, or of its knit: ``knit_zones[0].start``, ``knit_zones[1].denier``,
``knit_zones[0].knit.plies``."""
TUPLE_ENTRY_BOUNDS = {"wale_strut_lengths": (0.005, 10.0), "length_grade_rows": (-1.0, 1.0),
                      "length_grade_columns": (-1.0, 1.0)}
"""Bounds of one entry of a tuple parameter (the design's own check, Design._consistent)."""
FABRICATION_METRICS = frozenset(n for n in metrics_of_stage("pattern", "fabrication") if by_name(n).kind != "str")
"""The metrics known without form-finding (from the score card): an objective of these alone needs no job."""
MAX_BUDGET = 2000
OPS = {">=": lambda a, b: a >= b, "<=": lambda a, b: a <= b, "==": lambda a, b: a == b}


def _home(name: str) -> tuple[type[BaseModel], str]:
    """The model a (not indexed) variable is a field of, and the field's name there; KeyError if none."""
    dotted, zoned = DOTTED.match(name), ZONED.match(name)
    if zoned:
        if zoned.group(3) is not None and zoned.group(2) != "knit":
            raise KeyError(name)
        return (KnitMaterial, zoned.group(3)) if zoned.group(3) else (KnitZone, zoned.group(2))
    if dotted:
        if dotted.group(1) not in NESTED:
            raise KeyError(name)
        return NESTED[dotted.group(1)], dotted.group(2)
    return Design, name


def bounds_of(name: str) -> tuple[float, float, bool]:
    """(low, high, is_integer) of a numeric design field (or one entry of a tuple field, as
    ``wale_strut_lengths[0]``), from its schema; KeyError if none."""
    indexed = INDEXED.match(name)
    if indexed:
        if indexed.group(1) not in TUPLE_ENTRY_BOUNDS:
            raise KeyError(name)
        return (*TUPLE_ENTRY_BOUNDS[indexed.group(1)], False)
    model, name = _home(name)
    field = model.model_fields.get(name)
    if field is None or field.annotation not in (int, float, float | None):
        raise KeyError(name)
    lo, hi = -math.inf, math.inf
    for m in field.metadata:
        for attr in ("ge", "gt"):
            if getattr(m, attr, None) is not None:
                lo = float(getattr(m, attr))
        for attr in ("le", "lt"):
            if getattr(m, attr, None) is not None:
                hi = float(getattr(m, attr))
    return lo, hi, field.annotation is int


def default_variables(base: Mapping[str, Any]) -> list[str]:
    """The default variables for a base design, the tuple entries spelled out."""
    out: list[str] = []
    for name in DEFAULT_VARIABLES:
        if name.endswith("[]"):
            field = name[:-2]
            out += [f"{field}[{k}]" for k in range(len(_tuple_value(base, field)))]
        else:
            out.append(name)
    return out


def _tuple_value(base: Mapping[str, Any], field: str) -> tuple[Any, ...]:
    value = base.get(field)
    if value is None:
        default = Design.model_fields[field].default
        value = default if isinstance(default, tuple | list) else ()
    return tuple(value)


def apply_point(base: Mapping[str, Any], point: Mapping[str, Any]) -> dict[str, Any]:
    """The base design's parameters with the variables of ``point`` set (tuple entries too);
    ValueError naming the variable when an index is past the end of the base's tuple."""
    out = dict(base)
    for name, value in point.items():
        zoned = ZONED.match(name)
        if zoned:
            k = int(zoned.group(1))
            zones = [z.model_dump() if isinstance(z, BaseModel) else dict(z) for z in _tuple_value(out, "knit_zones")]
            if k >= len(zones):
                raise ValueError(f"{name} is past the end of the base design's knit_zones ({len(zones)} zones)")
            if zoned.group(3):
                knit = zones[k].get("knit", {})
                knit = knit.model_dump() if isinstance(knit, BaseModel) else dict(knit)
                zones[k] = {**zones[k], "knit": {**knit, zoned.group(3): value}}
            else:
                zones[k] = {**zones[k], zoned.group(2): value}
            out["knit_zones"] = tuple(zones)
            continue
        dotted = DOTTED.match(name)
        if dotted:
            part = out.get(dotted.group(1))
            part = part.model_dump() if isinstance(part, BaseModel) else dict(part or {})
            out[dotted.group(1)] = {**part, dotted.group(2): value}
            continue
        indexed = INDEXED.match(name)
        if indexed is None:
            out[name] = value
            continue
        field, k = indexed.group(1), int(indexed.group(2))
        entries = list(_tuple_value(out, field))
        if k >= len(entries):
            raise ValueError(f"{name} is past the end of the base design's {field} ({len(entries)} entries, "
                             f"indices 0 to {len(entries) - 1})")
        entries[k] = value
        out[field] = tuple(entries)
    return out


def point_of(params: Mapping[str, Any], names: list[str]) -> dict[str, Any] | None:
    """The values of the variables ``names`` in a design's parameters (None if one is missing)."""
    out: dict[str, Any] = {}
    for name in names:
        zoned = ZONED.match(name)
        if zoned:
            zones = params.get("knit_zones") or ()
            k = int(zoned.group(1))
            if k >= len(zones):
                return None
            zone = zones[k].model_dump() if isinstance(zones[k], BaseModel) else zones[k]
            value = (zone.get("knit") or {}).get(zoned.group(3)) if zoned.group(3) else zone.get(zoned.group(2))
            if value is None:  # an unset denier (the body's), or a knit field the request left to its default
                return None
            out[name] = value
            continue
        dotted = DOTTED.match(name)
        if dotted:
            part = params.get(dotted.group(1))
            if not isinstance(part, Mapping) or part.get(dotted.group(2)) is None:
                return None
            out[name] = part[dotted.group(2)]
            continue
        indexed = INDEXED.match(name)
        if indexed is None:
            if name not in params:
                return None
            out[name] = params[name]
            continue
        entries = params.get(indexed.group(1))
        k = int(indexed.group(2))
        if not isinstance(entries, list | tuple) or k >= len(entries):
            return None
        out[name] = entries[k]
    return out


class CampaignSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    preset: str | None = None
    design: dict[str, Any] | None = None
    overrides: dict[str, Any] | None = None
    variables: dict[str, tuple[float, float]] | None = Field(
        default=None, description="parameter -> [low, high]; default: the pattern's geometric parameters")
    objective: Any = "paper"
    constraints: dict[str, Any] = Field(
        default_factory=dict, description='metric -> [">=" | "<=" | "==", value]; "feasible": true; "verdict": '
                                          '["in", ["feasible", "form only"]] (the linear sketch model is never '
                                          'feasible, at best form only)')
    budget: int = Field(default=300, ge=1, le=MAX_BUDGET, strict=True, description="evaluations")
    seed: int = Field(default=1, ge=0, le=2**31 - 1, strict=True)
    parallelism: int = Field(default=4, ge=1, le=64, strict=True, description="evaluations in flight at once")
    method: Literal["rbfopt", "random", "lhs", "gradient"] = Field(
        default="rbfopt",
        description="'rbfopt' (the paper's), the baselines 'random' and 'lhs', or 'gradient': sequential quadratic "
                    "programming (scipy's SLSQP) from the base design on the metrics' gradients (each evaluation a "
                    "job that differentiates its form, core.explore.gradients), its numeric constraints as the "
                    "program's; a local method for continuous variables and an objective linear in the metrics")
    seed_from_catalog: bool = Field(default=True, description="start RBFOpt from matching catalog shells")
    _bounds: dict[str, tuple[float, float, bool]] | None = PrivateAttr(default=None)

    @field_validator("variables")
    @classmethod
    def _variables(cls, v: dict[str, tuple[float, float]] | None) -> dict[str, tuple[float, float]] | None:
        if v is None:
            return v
        if not v:
            raise ValueError("give at least one variable")
        for name, (lo, hi) in v.items():
            try:
                f_lo, f_hi, _ = bounds_of(name)
            except KeyError:
                raise ValueError(f"{name}: not a numeric design parameter (or an entry of one, as "
                                 f"wale_strut_lengths[0], or a field of {', '.join(sorted(NESTED))}, as "
                                 f"footing.base_mass)") from None
            if not (math.isfinite(lo) and math.isfinite(hi)) or not lo < hi:
                raise ValueError(f"{name}: empty bounds [{lo}, {hi}] (low must be below high)")
            if lo < f_lo or hi > f_hi:
                raise ValueError(f"{name}: bounds [{lo}, {hi}] leave the field's range [{f_lo}, {f_hi}]")
        return v

    @field_validator("constraints")
    @classmethod
    def _constraints(cls, v: dict[str, Any]) -> dict[str, Any]:
        for name, rule in v.items():
            if isinstance(rule, bool):
                continue
            if (isinstance(rule, list | tuple) and len(rule) == 2 and rule[0] == "in" and isinstance(rule[1], list)
                    and rule[1] and all(isinstance(x, str) for x in rule[1])):
                continue
            if not (isinstance(rule, list | tuple) and len(rule) == 2 and isinstance(rule[0], str) and rule[0] in OPS):
                raise ValueError(f'{name}: a constraint is [">=" | "<=" | "==", value], ["in", [text, ...]] or true')
        return v

    @model_validator(mode="after")
    def _objective(self) -> CampaignSpec:
        objective_metrics(self.objective)  # raises ValueError naming the problem
        if self.method == "gradient":
            linear_objective(self.objective)  # raises ValueError naming the problem
            ints = [n for n in (self.variables or {}) if bounds_of(n)[2]]
            if ints:
                raise ValueError(f"variables: {', '.join(ints)} take integer values: the 'gradient' method needs "
                                 f"continuous variables (use rbfopt)")
        if (self.preset is None) == (self.design is None):
            raise ValueError("give a preset or a design (one of them)")
        try:  # every tuple entry a variable names exists in the base design
            apply_point(self.base_params(), {name: lo for name, (lo, _) in (self.variables or {}).items()})
        except ValueError as exc:
            raise ValueError(f"variables: {exc}") from None
        return self

    def base_params(self) -> dict[str, Any]:
        """The base design's parameters as given (preset and overrides, or the design), unvalidated."""
        from core.shell.presets import PRESETS

        if self.design is not None:
            return dict(self.design)
        return {**PRESETS.get(self.preset or "", {}), **(self.overrides or {})}

    def bounds(self) -> dict[str, tuple[float, float, bool]]:
        """Variable -> (low, high, is_integer); unset, the defaults: ranges around the base design
        (:func:`default_ranges`, which validates designs: computed once per spec)."""
        if self._bounds is None:
            names = self.variables or default_ranges(self.base_params())
            self._bounds = {n: (float(lo), float(hi), bounds_of(n)[2]) for n, (lo, hi) in names.items()}
        return dict(self._bounds)


DEFAULT_SPAN = 0.25
"""Default variables range over +-25 % of the base design's value (the paper's sliders move the
calibrated pattern, they do not span the schema)."""


def default_ranges(base: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """The default variables' ranges: +-DEFAULT_SPAN of each base value (10 % of the schema's span
    for a zero value), inside the schema, and each end pulled back towards the base (halving, up to
    8 times) until the design with that one value changed is valid. The whole box is not certain
    to be valid, but its edges are, and the base is at its centre."""
    try:
        Design(**base)
    except (ValueError, TypeError):
        valid_base = False
    else:
        valid_base = True
    out: dict[str, tuple[float, float]] = {}
    for name in default_variables(base):
        f_lo, f_hi, integer = bounds_of(name)
        value = point_of(base, [name])
        v = float(value[name]) if value else 0.5 * (max(f_lo, -1e3) + min(f_hi, 1e3))
        span = DEFAULT_SPAN * abs(v) if v else 0.1 * (min(f_hi, 1e3) - max(f_lo, -1e3))
        ends = []
        for end in (max(f_lo, v - span), min(f_hi, v + span)):
            for _ in range(8):
                if not valid_base or _valid(base, name, end):
                    break
                end = v + 0.5 * (end - v)
            ends.append(round(end) if integer else end)
        lo, hi = ends
        if not lo < hi:
            lo, hi = max(f_lo, v - 1e-6 * max(1.0, abs(v))), min(f_hi, v + 1e-6 * max(1.0, abs(v)))
        out[name] = (lo, hi)
    return out


def _valid(base: Mapping[str, Any], name: str, value: float) -> bool:
    try:
        Design(**apply_point(base, {name: value}))
    except (ValueError, TypeError):
        return False
    return True


def invalid_score(spec: CampaignSpec, point: Mapping[str, Any]) -> float:
    """The value of a point that is no valid design: FAILED plus its distance from the base design
    (the centre of the default box, a valid design), in units of each variable's range, times
    PENALTY, so the search is led back towards designs that exist instead of meeting a flat floor."""
    bounds = spec.bounds()
    base = point_of(spec.base_params(), list(bounds)) or {}
    distance = 0.0
    for name, (lo, hi, _) in bounds.items():
        if name in point and name in base and hi > lo:
            distance += ((float(point[name]) - float(base[name])) / (hi - lo)) ** 2
    return FAILED + PENALTY * math.sqrt(distance)


def objective_label(objective: Any) -> tuple[str, bool]:
    """(label, maximized) of an objective as the user asked for it: ``apex_height (maximized)``, True."""
    if isinstance(objective, dict) and set(objective) == {"maximize"}:
        return f"{objective['maximize']} (maximized)", True
    if isinstance(objective, dict) and set(objective) == {"minimize"}:
        return f"{objective['minimize']} (minimized)", False
    name = objective if isinstance(objective, str) else next(iter(objective), "objective")
    return f"{name} objective (minimized)", False


def as_shown(objective: Any, raw: float | None) -> tuple[str, float] | None:
    """An evaluation's raw objective (without penalties: :func:`score`'s second value) as the user asked for it:
    (label, value). A maximized metric is searched as its negative and shown as itself (``apex_height
    (maximized)``, 3.169, not -3.169). None when the evaluation gave no value."""
    if raw is None or not math.isfinite(raw):
        return None
    label, maximized = objective_label(objective)
    return label, -raw if maximized else raw


def objective_metrics(objective: Any) -> list[str]:
    """The metrics an objective reads; ValueError when it is malformed."""
    if objective == "paper":
        return ["pocket_intersections", "petal_width"]
    if isinstance(objective, dict):
        if set(objective) in ({"minimize"}, {"maximize"}):
            (metric,) = objective.values()
            if isinstance(metric, str):
                return [metric]
        if set(objective) == {"weights"} and isinstance(objective["weights"], dict) and objective["weights"]:
            return list(objective["weights"])
        if "tchebycheff" in objective and set(objective) <= {"tchebycheff", "ideal", "scale", "weights", "rho"}:
            senses = objective["tchebycheff"]
            ideal = objective.get("ideal", {})
            if not isinstance(senses, dict) or not 2 <= len(senses) <= 3:
                raise ValueError("objective.tchebycheff: 2 or 3 metrics, each 'min' or 'max'")
            if any(s not in ("min", "max") for s in senses.values()):
                raise ValueError("objective.tchebycheff: each metric is 'min' or 'max'")
            missing = [m for m in senses if m not in ideal]
            if missing:
                raise ValueError(f"objective.ideal: give the ideal value of {', '.join(missing)}")
            return list(senses)
    raise ValueError('objective: "paper", {"minimize": METRIC}, {"maximize": METRIC}, {"weights": {...}} or '
                     '{"tchebycheff": {...}, "ideal": {...}}')


def linear_objective(objective: Any) -> dict[str, float]:
    """The weights of an objective that is linear in the metrics (``minimize``, ``maximize`` or ``weights``): what
    the 'gradient' method differentiates; ValueError for another."""
    if isinstance(objective, dict) and set(objective) == {"minimize"}:
        return {str(objective["minimize"]): 1.0}
    if isinstance(objective, dict) and set(objective) == {"maximize"}:
        return {str(objective["maximize"]): -1.0}
    if isinstance(objective, dict) and set(objective) == {"weights"}:
        return {str(m): float(w) for m, w in objective["weights"].items()}
    raise ValueError("objective: the 'gradient' method needs {\"minimize\": M}, {\"maximize\": M} or {\"weights\": "
                     "{...}} (linear in the metrics; the paper's count of intersections and a Tchebycheff "
                     "scalarization have no gradient: use rbfopt)")


def smooth_constraints(constraints: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """The numeric inequality constraints (metric -> (sign, threshold): ``sign * (metric - threshold) >= 0``) that
    the 'gradient' method gives its program; flags, text and equalities only enter the score."""
    out = {}
    for name, rule in constraints.items():
        if isinstance(rule, list | tuple) and len(rule) == 2 and rule[0] in (">=", "<=") \
                and isinstance(rule[1], int | float) and not isinstance(rule[1], bool):
            out[name] = (1.0 if rule[0] == ">=" else -1.0, float(rule[1]))
    return out


def needs_form(spec: CampaignSpec) -> bool:
    """False when the objective and constraints read fabrication metrics only: no form-finding."""
    used = set(objective_metrics(spec.objective)) | set(spec.constraints)
    return not used <= FABRICATION_METRICS


def _num(metrics: Mapping[str, Any], name: str) -> float | None:
    v = metrics.get(name)
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, int | float) and math.isfinite(v):
        return float(v)
    return None


def score(spec: CampaignSpec, metrics: Mapping[str, Any] | None, bed_width: float) -> tuple[float, float | None]:
    """(value to minimize with penalties, raw objective or None) of one evaluation."""
    raw = None if metrics is None else _raw_objective(spec.objective, metrics, bed_width)
    if metrics is None or raw is None:
        return FAILED, None
    return _penalized(raw, spec.constraints, metrics), raw


def _raw_objective(obj: dict[str, Any] | str, metrics: Mapping[str, Any], bed_width: float) -> float | None:
    """The objective before penalties (to minimize), or None when a metric it needs is missing."""
    if obj == "paper":
        n, w = _num(metrics, "pocket_intersections"), _num(metrics, "petal_width")
        return None if n is None or w is None else n + 100.0 * max(0.0, w - bed_width)
    assert isinstance(obj, dict)
    if "minimize" in obj:
        return _num(metrics, obj["minimize"])
    if "maximize" in obj:
        v = _num(metrics, obj["maximize"])
        return None if v is None else -v
    if "weights" in obj and "tchebycheff" not in obj:
        parts = [(_num(metrics, m), float(w)) for m, w in obj["weights"].items()]
        known = [(v, w) for v, w in parts if v is not None]
        return sum(v * w for v, w in known) if len(known) == len(parts) else None
    senses, ideal = obj["tchebycheff"], obj["ideal"]
    scale, weights, rho = obj.get("scale", {}), obj.get("weights", {}), float(obj.get("rho", 0.05))
    dists = []
    for m, sense in senses.items():
        v = _num(metrics, m)
        if v is None:
            return None
        d = (v - ideal[m]) if sense == "min" else (ideal[m] - v)
        dists.append(float(weights.get(m, 1.0)) * max(d, 0.0) / float(scale.get(m, 1.0)))
    return max(dists) + rho * sum(dists)


def _penalized(raw: float, constraints: dict[str, Any], metrics: Mapping[str, Any]) -> float:
    """``raw`` plus what each broken constraint adds, in order: twice the penalty for a missing
    metric or a wrong flag, the penalty plus the relative violation for a broken bound."""
    total = raw
    for name, rule in constraints.items():
        v = _num(metrics, name)
        if isinstance(rule, bool):
            if v is None or bool(v) != rule:
                total += PENALTY * 2.0
            continue
        if rule[0] == "in" or isinstance(rule[1], str):  # a text metric: one of the values
            if metrics.get(name) not in (rule[1] if rule[0] == "in" else [rule[1]]):
                total += PENALTY * 2.0
            continue
        op, threshold = rule[0], float(rule[1])
        if v is None:
            total += PENALTY * 2.0
        elif not OPS[op](v, threshold):
            total += PENALTY * (1.0 + abs(v - threshold) / max(1.0, abs(threshold)))
    return total
