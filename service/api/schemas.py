"""What each route takes and returns: the request bodies and the response models the OpenAPI document
publishes and FastAPI checks every response against. Open content (a design, a score card, a form)
stays a JSON object."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from core.shell.scorecard import Metric, by_name
from service.store.models import METRIC_COLUMNS

__all__ = [
    "CampaignOut", "FieldError", "Problem",
    "ExportOut", "FieldsOut", "GeometryOut", "HealthOut", "JobOut", "ParetoOut", "RunsOut", "SampleOut",
    "ShellOut", "ShellPage", "SweepOut",
]

Json = dict[str, Any]


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class FieldError(BaseModel):
    """One offending field of a request: where it is (query, path or body, then the field's path), what is
    wrong with it and its limit, and the kind of error."""

    loc: list[str | int]
    msg: str
    type: str


class Problem(BaseModel):
    """An error, as RFC 9457 problem details (``application/problem+json``)."""

    model_config = ConfigDict(extra="allow")  # RFC 9457 3.2: extension members

    type: str = "about:blank"
    """A URI naming the problem (``/problems/{name}`` documents it), or about:blank: the status says it all."""
    title: str
    status: int
    detail: str
    """What went wrong with this request, in one sentence."""
    instance: str | None = None
    """The path the request asked for."""
    errors: list[FieldError] | None = None
    """Each invalid field (422), or the limit a quota (429) or an ownership check (403) refused."""


class JobOut(_Out):
    id: int
    status: str
    design_id: int
    sweep_id: int | None
    attempts: int
    error: str | None
    created_at: str | None
    started_at: str | None
    finished_at: str | None
    result: str | None
    """The shell's URL once the job is done."""
    gradients_of: list[str] | None = None
    """The parameters the job asked the gradients for."""
    gradients: dict[str, Any] | None = None
    """Once done: ``{"parameters", "metrics", "gradient": {metric: {parameter: d}}, "differentiable", "kinks",
    "solves", "accuracy"}`` of the form's metrics and, where the design runs the structure stage, its demands
    (utilizations, displacement: ``holder`` names the load case that holds each; ``structure_error`` why there are
    none); or ``{"parameters", "error"}`` when the form has none (not converged, crossing contact, a table...)."""


class JobPage(_Out):
    items: list[JobOut]
    next_after: int | None
    """Pass it as ``after`` for the next page (None: this was the last)."""


class ExportOut(_Out):
    """A knit export as queued work: its state and progress, then where to download its file."""

    id: int
    shell_id: int
    solver_version: str
    options: Json
    status: str
    """queued, running, done, failed or cancelled (nobody asked about it for a while: ask again)."""
    progress: float
    """0 to 1."""
    stage: str | None
    """What the worker is doing (a section written, the knitout check's programs run, ...)."""
    error: str | None
    attempts: int
    check: str | None
    """The knitout check's verdict once done: passed, failed, skipped or not run."""
    size: int | None
    filename: str | None
    created_at: str | None
    started_at: str | None
    finished_at: str | None
    download: str | None
    """The file's URL once done."""


class SweepOut(_Out):
    id: int
    n: int
    expanded: int
    """Points queued so far: a large sweep's points are queued in chunks after the request returns."""
    queued: int
    running: int
    done: int
    failed: int
    """Designs whose evaluation failed (invalid parameters, a crash): the job's ``error`` says why."""
    feasible: int
    """Designs done whose verdict is 'feasible': they would stand (physical model, structure stage)."""
    form_only: int
    """Designs done whose shape and knitting pass with no structural verdict (the linear sketch model)."""
    infeasible: int
    """Designs done that fail a check (their reasons say which)."""
    cancelled: int = 0
    """Designs cancelled with their sweep (DELETE)."""
    cancelled_at: str | None = None
    """When the sweep was cancelled (no more of its points are queued)."""
    rate_per_s: float
    """Designs computed per second since the sweep was queued."""
    eta_s: float | None
    """Seconds to go at that rate (None before the first design is done)."""


class CampaignBest(_Out):
    design_id: int | None
    shell_id: int | None
    design: Json | None
    metrics: Json | None
    point: dict[str, Any] | None


class CampaignLinks(_Out):
    history_png: str
    best_shell: str | None


class CampaignOut(_Out):
    id: int
    status: str
    method: str | None
    objective: Any
    budget: int | None
    evaluations: int
    best_value: float | None
    """The searched value of the best evaluation: minimized, with its penalties (a maximized metric's negative)."""
    best_objective: dict[str, Any] | None = None
    """The best evaluation's objective as asked for, without its penalties: {"label": "apex_height (maximized)",
    "value": 3.169, "penalized": false} (``penalized``: its searched value carries a broken constraint's penalty);
    None until an evaluation gave a value."""
    best: CampaignBest | None
    message: str | None
    created_at: str | None
    finished_at: str | None
    links: CampaignLinks
    history: list[float] | None = None
    """The value of every evaluation in order (absent where the route leaves it out)."""
    history_penalized: list[bool] | None = None
    """Per evaluation: its value carries a penalty (a broken constraint, a failed or invalid point)."""


def _describe(metric: Metric) -> str:
    unit = f" ({metric.unit})" if metric.unit else ""
    better = f"; {metric.better} is better" if metric.better else ""
    return f"{metric.description}{unit}; stage {metric.stage}{better}"


class _ShellItemBase(BaseModel):
    model_config = ConfigDict(extra="allow")  # the design parameters a client names in ``fields``
    id: int
    params: Json | None = None


_METRIC_FIELDS: dict[str, Any] = {
    name: (kind | None, Field(None, description=_describe(by_name(name)))) for name, kind in METRIC_COLUMNS.items()}
ShellItem = create_model("ShellItem", __base__=_ShellItemBase, **_METRIC_FIELDS)
"""One shell of a catalog page: the metrics asked for (all by default), the design (``params``)
and any design parameters named in ``fields``."""


class ShellPage(_Out):
    items: list[ShellItem]  # type: ignore[valid-type]
    next_cursor: str | None


class Objective(_Out):
    metric: str
    sense: str


class ParetoOut(_Out):
    objectives: list[Objective]
    considered: int
    items: list[dict[str, bool | int | float]]
    """The non-dominated shells: id and the objectives' values."""


class SampleOut(_Out):
    total: int
    step: int
    sampled: bool
    fields: list[str]
    columns: dict[str, list[bool | int | float | str | None]]


class RunsOut(_Out):
    sweeps: list[SweepOut | None]
    campaigns: list[CampaignOut | None]


class MetricInfo(_Out):
    unit: str
    description: str
    stage: str
    better: str | None = None
    """'max', 'min', or left out when neither is better (the response leaves out what is None)."""


class FieldsOut(_Out):
    metrics: dict[str, str]
    """Metric column -> flag, int, float or text."""
    parameters: list[str]
    about: dict[str, MetricInfo]
    """Metric column -> its unit, meaning, stage and which way is better (the score card)."""
    varying: dict[str, list[str]] | None = None
    """With ``varying=true``: the ``parameters`` and ``metrics`` that differ between the selected shells."""


class ShellOut(_Out):
    id: int
    design_id: int
    solver_version: str
    design: Json | None
    metrics: Json
    form: Json | None


class FlatPattern(_Out):
    ends: list[list[float]]
    kind: list[int]
    outlines: list[list[list[float]]]
    feet: list[int]


class GeometryOut(_Out):
    flat: FlatPattern
    triangles: list[list[int]]
    form: Json | None
    metrics: Json
    sections: list[str]


class HealthOut(_Out):
    database: str
    status: str = Field(description="ok, or degraded (see warnings)")
    warnings: list[str] = Field(description="what needs attention, e.g. jobs waiting and no worker seen")
    queue_depth: int
    running: int
    workers_seen: int
    drivers_seen: int
    jobs_finished_last_minute: int
    exports_queued: int = Field(description="knit exports waiting for a worker")
    exports_running: int
    disk_free_mb: float | None = Field(default=None, description="free space of the embedded catalog's disk, MB "
                                                                 "(None on PostgreSQL)")


# ---------------------------------------------------------------- inputs

class DesignIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    design: dict[str, Any] | None = None
    preset: str | None = None
    overrides: dict[str, Any] | None = None


class JobIn(DesignIn):
    gradients: list[str] | None = Field(
        default=None, max_length=20,
        description="also the gradients of every continuous metric of the form with respect to these parameters "
                    "(named as a campaign names them: course_stretch, wale_strut_lengths[0], knit.plies), by one "
                    "solve each with the tangent at the form (core.explore.gradients); the job's status carries them "
                    "once done")


class SweepIn(DesignIn):
    vary: dict[str, list[float]] = Field(description="parameter name -> [low, high]")
    method: Literal["grid", "random", "lhs", "sobol"] = "sobol"
    n: int = Field(default=100, ge=1, le=1_000_000, strict=True)
    seed: int = Field(default=0, ge=0, le=2**32 - 1, strict=True)


Format = Literal["zip", "knitout", "stitchmap", "manifest", "assembly", "obj", "glb", "3dm", "compas", "speckle", "dat"]
Validate = Literal["auto", "true", "false"]
class ExportIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    format: Format = "zip"
    section: str | None = Field(default=None, max_length=100, description="one section (knitout, stitchmap, dat)")
    validate_knitout: Validate = Field(default="auto", alias="validate",
                                       description="run the knitout on knitout-interpreter; auto: when small enough")
    dat: bool = Field(default=False, description="add Shima DAT files to the zip (about a minute a small section)")
    membrane_resolution: float | None = Field(
        default=None, description="re-evaluate the form at this membrane resolution (m) before exporting it "
                                  "(geometry, assembly; the manifest says which level and its error): a sweep runs "
                                  "coarse, the chosen shell is exported fine. Unset: the shell's own level")
