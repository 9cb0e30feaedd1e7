"""The JSON form-finding problem: ``{"network": {...}, "solver": {...}}``.

Used by ``knitshell formfind`` and (later) the API, so both validate alike.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from core.engine.network import NetworkError, NetworkSpec, network_from_spec
from core.engine.solver import SolveResult, SolverOptions, solve

__all__ = ["ProblemSpec", "SolverSpec", "InputError", "parse_problem", "solve_problem"]


class SolverSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    tolerance: float = Field(default=1e-9, gt=0, lt=1, description="relative residual")
    max_iterations: int = Field(default=200_000, ge=0, le=100_000_000)
    max_seconds: float = Field(default=600.0, gt=0, le=86_400,
                               description="a wall-clock safety cap, s: a solve that reaches it ends timeout")
    newton: bool = True
    compute_stability: bool = True
    perturbation: list[float] | list[list[float]] | None = Field(
        default=None, description="initial displacement of the free nodes, m: [dx, dy, dz] or one per node"
    )
    initial_velocity: list[float] | list[list[float]] | None = None

    def options(self) -> SolverOptions:
        return SolverOptions(**self.model_dump())


class ProblemSpec(BaseModel):
    model_config = ConfigDict(extra="forbid")

    network: NetworkSpec
    solver: SolverSpec = Field(default_factory=SolverSpec)


class InputError(ValueError):
    """Bad input, with one line per problem naming the field (``network.members.3.rest_length``)."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("; ".join(problems))
        self.problems = problems


def _loc(parts: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in parts)


def parse_problem(data: Any) -> ProblemSpec:
    """Validate a decoded JSON problem; raise :class:`InputError` naming every bad field."""
    try:
        return ProblemSpec.model_validate(data)
    except ValidationError as exc:
        raise InputError([f"{_loc(e['loc'])}: {e['msg']}" for e in exc.errors()]) from None


def solve_problem(spec: ProblemSpec) -> SolveResult:
    """Assemble and solve; network rule violations raise :class:`InputError`."""
    try:
        net = network_from_spec(spec.network)
    except NetworkError as exc:
        raise InputError([f"network.{exc.field}: {exc.message}"]) from None
    return solve(net, options=spec.solver.options())
