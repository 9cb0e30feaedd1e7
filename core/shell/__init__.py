"""The shell model: from design parameters to a scored, form-found knit tensegrity shell.

Pipeline: ``design`` (the validated parameter model) -> ``pattern`` (reciprocal strut units on
the flat petals; the design asks it whether its layout fits the outline) -> ``cable_net``
(Delaunay net on the strut ends) -> ``shell`` (the network with feet on the ground) ->
``metrics`` (height, footprint, openings, curvature) -> ``fabrication`` (can the petals be
knitted) -> ``evaluation`` (the front door: compute only what is asked for). ``presets`` holds the
named designs, ``preview`` the pictures.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from core._lazy import front_door

if TYPE_CHECKING:
    from core.shell.design import DESIGN_VERSION, Design, MachineProfile
    from core.shell.evaluation import Compute, Evaluation, evaluate
    from core.shell.presets import PRESETS, preset
    from core.shell.preview import preview_png

__all__ = [
    "DESIGN_VERSION", "PRESETS", "Compute", "Design", "Evaluation", "MachineProfile", "evaluate", "preset",
    "preview_png",
]
_HOMES = {
    "DESIGN_VERSION": "design", "Design": "design", "MachineProfile": "design",
    "Compute": "evaluation", "Evaluation": "evaluation", "evaluate": "evaluation",
    "PRESETS": "presets", "preset": "presets", "preview_png": "preview",
}
__getattr__, __dir__ = front_door(__name__, _HOMES)
