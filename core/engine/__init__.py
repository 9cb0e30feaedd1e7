"""The engine: a network of struts and cables, form-found to equilibrium.

Pipeline: ``network`` (validated arrays, assembled once) -> ``elements`` (one module per element:
members, hinges, contacts, folds, membranes) -> ``mechanics`` (the vectorized residual) -> ``relax``
(kinetic-damping dynamic relaxation, compiled) -> ``tangent`` (the active set and the tangent
stiffness) -> ``linsolve`` (LDL^T and LU solves) -> ``newton`` (the damped polish) -> ``stability``
(smallest stiffness eigenvalue) -> ``solver`` (the front door: one result type with a status on every
path). ``problem`` reads the JSON problem, ``formpack`` packs a form.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from core._lazy import front_door
from core.versions import SOLVER_VERSION

if TYPE_CHECKING:
    from core.engine.elements.contacts import contact_gradient
    from core.engine.formpack import pack_form, unpack_form
    from core.engine.network import Network, NetworkError, build_network
    from core.engine.problem import InputError, parse_problem, solve_problem
    from core.engine.solver import CONTACT_SETS, SolveResult, SolverOptions, Status, polish, solve, stopped_at

__all__ = [
    "CONTACT_SETS", "SOLVER_VERSION", "InputError", "Network", "NetworkError", "SolveResult", "SolverOptions", "Status",
    "build_network", "contact_gradient", "pack_form", "parse_problem", "polish", "solve", "solve_problem",
    "stopped_at", "unpack_form",
]
_HOMES = {
    "CONTACT_SETS": "solver", "SOLVER_VERSION": "solver", "SolveResult": "solver", "SolverOptions": "solver",
    "Status": "solver",
    "solve": "solver", "polish": "solver", "stopped_at": "solver", "contact_gradient": "elements.contacts",
    "Network": "network", "NetworkError": "network", "build_network": "network",
    "InputError": "problem", "parse_problem": "problem", "solve_problem": "problem",
    "pack_form": "formpack", "unpack_form": "formpack",
}
__getattr__, __dir__ = front_door(__name__, _HOMES)
