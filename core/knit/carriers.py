"""The yarn carriers' numbers, in one place: 1 the body, 2 and 3 the waste yarn (left and right
halves of the bed) when the outside is knitted in waste yarn, then the pocket carriers, then one a knit zone."""

from __future__ import annotations

from core.shell.design import MachineProfile

__all__ = ["BODY_CARRIER", "WASTE_LEFT", "WASTE_RIGHT", "pocket_carriers", "zone_carrier"]

BODY_CARRIER = 1
WASTE_LEFT = 2
WASTE_RIGHT = 3


def pocket_carriers(machine: MachineProfile) -> list[int]:
    """The carriers threaded with the pocket yarn: ``pockets_per_course`` of them after the
    body's and the waste yarn's."""
    first = BODY_CARRIER + 1 + machine.waste_carriers
    return list(range(first, first + machine.pockets_per_course))


def zone_carrier(machine: MachineProfile, k: int) -> int:
    """The carrier of knit zone ``k`` (``Design.knit_zones[k]``): after the pocket carriers."""
    return BODY_CARRIER + 1 + machine.waste_carriers + machine.pockets_per_course + k
