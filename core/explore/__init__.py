"""Exploring the design space: campaign objectives, sampling, search, Pareto fronts.

Pipeline: ``objective`` (a campaign spec and how an evaluation is scored) -> ``sampling`` (grid,
random, Latin hypercube, Sobol) -> ``optimizer`` (the front door: RBFOpt or a baseline over a batch
evaluator) -> ``pareto`` (non-dominated sets) -> ``plots`` (convergence curves).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from core._lazy import front_door

if TYPE_CHECKING:
    from core.explore.objective import CampaignSpec, score
    from core.explore.optimizer import SearchResult, search
    from core.explore.pareto import pareto_front
    from core.explore.plots import convergence_png
    from core.explore.sampling import sample

__all__ = ["CampaignSpec", "SearchResult", "convergence_png", "pareto_front", "sample", "score", "search"]
_HOMES = {
    "CampaignSpec": "objective", "score": "objective", "pareto_front": "pareto", "convergence_png": "plots",
    "sample": "sampling", "SearchResult": "optimizer", "search": "optimizer",
}
__getattr__, __dir__ = front_door(__name__, _HOMES)
