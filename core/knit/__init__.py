"""The knit export: the flat membrane as CNC knitting instructions and assembly documents.

Pipeline: ``plan`` (stitch maps, sections, pockets, carriers, seams, estimates) -> ``knitout``
(one knitout program per section) -> ``stitchmap`` (indexed PNGs) -> ``assembly`` (cut list,
footings, insertion order) -> ``geometry`` (OBJ, glb, 3dm) -> ``export`` (the front door: the
files a request asks for, as bytes).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from core._lazy import front_door

if TYPE_CHECKING:
    from core.knit.export import FORMATS, NEEDS_FORM, export_files, knitout_for_bed
    from core.knit.plan import KnitPlan, KnitPlanError, knit_plan, section_names

__all__ = [
    "FORMATS", "NEEDS_FORM", "KnitPlan", "KnitPlanError", "export_files", "knit_plan", "knitout_for_bed",
    "section_names",
]
_HOMES = {
    "FORMATS": "export", "NEEDS_FORM": "export", "export_files": "export", "knitout_for_bed": "export",
    "KnitPlan": "plan", "KnitPlanError": "plan", "knit_plan": "plan", "section_names": "plan",
}
__getattr__, __dir__ = front_door(__name__, _HOMES)
