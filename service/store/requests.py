"""Requests into the catalog: designs from a body or a preset, and the limits of sweep ranges.
Every error is a :class:`CatalogError` naming the field (the API answers 422 with it)."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from core.shell.design import Design
from core.shell.presets import PRESETS

__all__ = ["INTEGER_FIELDS", "NUMERIC_FIELDS", "CatalogError", "QuotaExceeded", "check_owner", "design_from_request",
           "gradient_errors",
           "field_bound_violation", "sweep_errors"]


class CatalogError(ValueError):
    """Bad request content: ``errors`` are (location, message) pairs."""

    def __init__(self, errors: list[tuple[str, str]]) -> None:
        super().__init__("; ".join(f"{loc}: {msg}" for loc, msg in errors))
        self.errors = errors


class NotOwner(CatalogError):
    """A key asked to change work another key owns (and is not an admin key)."""


class QuotaExceeded(CatalogError):
    """A key would have more work waiting than ``max_waiting_per_key`` (or more exports than
    ``max_exports_per_key``): a 429 with Retry-After."""


def check_owner(what: str, ident: int, owner: int | None, key_id: int | None, scope: str,
                action: str = "cancel") -> None:
    """NotOwner unless ``key_id`` owns the work (its ``owner``) or is an admin key: no key cancels another's; work
    queued from the command line (no owner) only an admin key may touch."""
    if scope == "admin" or (owner is not None and owner == key_id):
        return
    whose = "another key's" if owner is not None else "queued from the command line (no key owns it)"
    raise NotOwner([(what, f"{what} {ident} is {whose}: only its owner or an admin key may {action} it")])


def design_from_request(design: dict[str, Any] | None, preset: str | None,
                        overrides: dict[str, Any] | None, where: str = "design") -> Design:
    if (design is None) == (preset is None):
        raise CatalogError([(where, "give either design or preset")])
    if preset is not None:
        if preset not in PRESETS:
            raise CatalogError([("preset", f"unknown preset {preset!r}; presets: {', '.join(sorted(PRESETS))}")])
        data = {**PRESETS[preset], **(overrides or {})}
    else:
        data = {**(design or {}), **(overrides or {})}
    try:
        return Design.model_validate(data)
    except ValidationError as exc:
        raise CatalogError([(".".join([where, *map(str, e["loc"])]), e["msg"]) for e in exc.errors()]) from None


MAX_GRADIENTS = 20
"""Parameters a job may ask the gradients for (one solve each at the form)."""


def gradient_errors(params: dict[str, Any], names: list[str]) -> list[tuple[str, str]]:
    """What is wrong with a job's ``gradients``: each entry must be a continuous parameter of the design, named as a
    campaign names it (``course_stretch``, ``wale_strut_lengths[0]``, ``knit.plies``), at most :data:`MAX_GRADIENTS`."""
    from core.explore.objective import bounds_of, point_of

    if len(names) > MAX_GRADIENTS:
        return [("gradients", f"at most {MAX_GRADIENTS} parameters, got {len(names)}")]
    errors = []
    for k, name in enumerate(names):
        try:
            integer = bounds_of(name)[2]
        except KeyError:
            errors.append((f"gradients.{k}", f"{name!r} is no numeric design parameter (a field such as "
                                             f"course_stretch, an entry such as wale_strut_lengths[0], or a nested "
                                             f"field such as knit.plies)"))
            continue
        if integer:
            errors.append((f"gradients.{k}", f"{name!r} is an integer parameter: it has no derivative"))
        elif point_of(params, [name]) is None:
            errors.append((f"gradients.{k}", f"the design has no value for {name!r}"))
    return errors


NUMERIC_FIELDS = {name for name, f in Design.model_fields.items() if f.annotation in (int, float)}
INTEGER_FIELDS = frozenset(name for name, f in Design.model_fields.items() if f.annotation is int)


def sweep_errors(vary: dict[str, list[float]], n: int, max_points: int) -> list[tuple[str, str]]:
    """What is wrong with a sweep's ranges and size: names first, then each end against its field's limits."""
    errors = []
    for name, rng in vary.items():
        if name not in NUMERIC_FIELDS:
            choices = ", ".join(sorted(NUMERIC_FIELDS))
            errors.append((f"vary.{name}", f"not a numeric design parameter; one of {choices}"))
        elif len(rng) != 2 or not rng[0] <= rng[1]:
            errors.append((f"vary.{name}", "must be [low, high] with low <= high"))
    if not vary:
        errors.append(("vary", "name at least one parameter"))
    if n > max_points:
        errors.append(("n", f"at most {max_points} points a sweep (got {n})"))
    if errors:
        return errors
    for name, rng in vary.items():
        for end, value in zip(("low", "high"), rng, strict=True):
            problem = field_bound_violation(name, value)
            if problem:
                errors.append((f"vary.{name}", f"{end} {value}: {problem}"))
    return errors


def field_bound_violation(name: str, value: float) -> str | None:
    """The per-field limit (ge/gt/le/lt) a value breaks, as text; None when within."""
    for meta in Design.model_fields[name].metadata:
        for attr, test, word in (("ge", lambda v, b: v >= b, ">="), ("gt", lambda v, b: v > b, ">"),
                                 ("le", lambda v, b: v <= b, "<="), ("lt", lambda v, b: v < b, "<")):
            bound = getattr(meta, attr, None)
            if bound is not None and not test(value, bound):
                return f"{name} must be {word} {bound}"
    return None
