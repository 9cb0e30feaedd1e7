"""Stage 8: a section's stitch map as a knitout program (knitout 2, CMU Textiles Lab), pure text.

Course by course, from course 0 (the section's first) up:

1. closing: back loops of tubes that end below this course are transferred onto their front
   needles, which closes the pocket's top (its bottom, where the back layer was cast on, stays
   open for the strut end); fabric loops on needles that leave the fabric (shaping decreases)
   move onto the nearest fabric needle within the racking limit; waste loops under new fabric
   are dropped (waste yarn is dissolved anyway);
2. body: the body carrier knits the body stitches, piquet lacoste (knit-only courses alternating
   with courses where every other needle tucks, the tucking needles swapping every other time);
   an empty needle is cast on with a tuck;
3. pockets: each pocket patch's carrier knits its reinforcement and the pocket's front layer
   (single jersey) and, on knit-only courses, tucks onto the body needle on each side so the
   patch is knitted into the body (intarsia), then knits the pocket's back layer on the back bed
   in the other direction: a tube;
4. waste (``outside="waste_yarn"``): a left and a right carrier knit the waste stitches.

Carriers come in with ``inhook`` on their first course (first pass leftward, hook released
after it) and leave with ``outhook`` after their last; a pocket carrier comes back in for its
next patch. The section ends with the tubes closed and a chain bind-off of the fabric, then
every remaining loop dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.design import MachineProfile
from core.knit import BODY, BODY_CARRIER, FABRIC, WASTE, Section

__all__ = ["KnitoutProgram", "knitout"]

YARNS = {"body": "550D spandex-polyester", "pocket": "540D UHMWPE-spandex", "waste": "water-soluble waste yarn"}
# the header's yarn field is "size-plies colour" (knitout spec); the colour names the role
YARN_HEADER = {"body": "550-1 body", "pocket": "540-1 pocket", "waste": "300-1 waste"}


@dataclass(frozen=True)
class KnitoutProgram:
    text: str
    passes: int
    instructions: int
    tubes: int
    needle_offset: int
    """Bed needle of the section's needle 0."""


class _Writer:
    def __init__(self) -> None:
        self.lines: list[str] = []
        self.passes = 0
        self.instructions = 0
        self.rack = 0

    def op(self, line: str) -> None:
        self.lines.append(line)
        self.instructions += 1

    def set_rack(self, r: int) -> None:
        if r != self.rack:
            self.op(f"rack {r}")
            self.rack = r


def knitout(section: Section, machine: MachineProfile, *, title: str = "", bed: int | None = None) -> KnitoutProgram:
    """The knitout program of one section, centred on a bed of ``bed`` needles (default: the
    profile's ``needle_count``); ValueError when it does not fit."""
    m = machine
    codes, tube, region = section.map, section.tube, section.region
    height, width = codes.shape
    bed = m.needle_count if bed is None else bed
    if width > bed - 2 * m.edge_needles:
        raise ValueError(f"{section.name}: {width} needles exceed the bed ({bed} - 2 x {m.edge_needles} edge needles)")
    off = max(m.edge_needles, (bed - width) // 2)
    fab = np.isin(codes, FABRIC)
    w = _Writer()
    head = [";!knitout-2", ";;Machine: SWG091N2", f";;Gauge: {m.gauge}",
            ";;Carriers: " + " ".join(str(c) for c in range(1, m.carriers + 1)), ";;Position: Center"]
    for c, yarn in sorted(section.carriers.items()):
        head.append(f";;Yarn-{c}: {YARN_HEADER[yarn]}")
    for c, yarn in sorted(section.carriers.items()):
        head.append(f";carrier {c}: {YARNS[yarn]}")
    head += [f";knitshell section {section.name}" + (f" of {title}" if title else ""),
             f";{width} needles x {height} courses, bed needles {off}..{off + width - 1}; "
             f"machine: Shima Seiki MACH2XS {m.gauge}G ({m.needle_count} needles)"]
    front = [0] * width  # 0 empty, 1 fabric loop, 2 waste loop
    back = [False] * width
    direction: dict[int, str] = {}
    hooked: list[int] = []  # carrier on the yarn inserting hook, not yet released
    live: set[int] = set()
    tubes: set[int] = set()
    group_rows: dict[int, tuple[int, int]] = {}
    for g in np.unique(region[region >= 0]).tolist():
        rows = np.flatnonzero((region == g).any(axis=1))
        group_rows[int(g)] = (int(rows[0]), int(rows[-1]))
    group_carrier = section.patch_carriers
    half = width // 2

    def needle(i: int, bed: str = "f") -> str:
        return f"{bed}{off + i}"

    def bring_in(c: int) -> None:
        if c in live:
            return
        for h in hooked:
            w.op(f"releasehook {h}")
        hooked.clear()
        w.op(f"inhook {c}")
        hooked.append(c)
        live.add(c)
        direction[c] = "+"  # so the first pass goes leftward

    def after_pass(c: int) -> None:
        if c in hooked:
            w.op(f"releasehook {c}")
            hooked.remove(c)

    def take_out(c: int) -> None:
        if c in hooked:
            w.op(f"releasehook {c}")
            hooked.remove(c)
        w.op(f"outhook {c}")
        live.discard(c)

    def run(c: int, items: list[tuple[str, int, str]]) -> None:
        """One pass of carrier c: items (op, needle, bed) in rising needle order."""
        if not items:
            return
        d = "-" if direction[c] == "+" else "+"
        seq = items[::-1] if d == "-" else items
        for op, i, bed in seq:
            w.op(f"{op} {d} {needle(i, bed)} {c}")
        direction[c] = d
        w.passes += 1
        after_pass(c)

    for r in range(height):
        row_fab = fab[r]
        # 1. closing tubes, shaping decreases, dropping waste under new fabric
        closing = [i for i in range(width) if back[i] and tube[r, i] < 0]
        if closing:
            w.set_rack(0)
            for i in closing:
                w.op(f"xfer {needle(i, 'b')} {needle(i)}")
                back[i] = False
                front[i] = 1
            w.passes += 1
        leaving = [front[i] == 1 and not row_fab[i] for i in range(width)]
        for lo, hi in _runs(leaving):
            right = hi + 1 < width and row_fab[hi + 1]
            left = lo > 0 and row_fab[lo - 1]
            if hi - lo < 2 and (left or right):
                # a shaping decrease: each loop moves onto the fabric needle beside the run
                j = lo - 1 if left and not (right and hi - lo == 0 and lo >= width // 2) else hi + 1
                for i in range(lo, hi + 1):
                    w.set_rack(0)
                    w.op(f"xfer {needle(i)} {needle(i, 'b')}")
                    w.set_rack(j - i)
                    w.op(f"xfer {needle(i, 'b')} {needle(j)}")
                    front[i] = 0
                front[j] = 1
                w.set_rack(0)
                w.passes += 2
            else:
                # a wider run leaves (the petal tip, the cut): chain bind-off towards the fabric
                bring_in(BODY_CARRIER)
                toward = "+" if right or not left else "-"
                direction[BODY_CARRIER] = "-" if toward == "+" else "+"
                _bind_off(w, BODY_CARRIER, lo, hi, direction, needle)
                after_pass(BODY_CARRIER)
                end = hi if toward == "+" else lo
                if right or left:
                    j = end + 1 if toward == "+" else end - 1
                    w.set_rack(0)
                    w.op(f"xfer {needle(end)} {needle(end, 'b')}")
                    w.set_rack(j - end)
                    w.op(f"xfer {needle(end, 'b')} {needle(j)}")
                    w.set_rack(0)
                else:
                    w.op(f"drop {needle(end)}")
                for i in range(lo, hi + 1):
                    front[i] = 0
        under = [i for i in range(width) if front[i] == 2 and row_fab[i]]
        if under:
            for i in under:
                w.op(f"drop {needle(i)}")
                front[i] = 0
            w.passes += 1
        # 2. body
        body_items = []
        tuck_parity = {1: 0, 3: 1}.get(r % 4)
        for i in np.flatnonzero(codes[r] == BODY).tolist():
            if front[i] == 0:
                body_items.append(("tuck", i, "f"))
            elif tuck_parity is not None and i % 2 == tuck_parity:
                body_items.append(("tuck", i, "f"))
            else:
                body_items.append(("knit", i, "f"))
            front[i] = 1
        if body_items:
            bring_in(BODY_CARRIER)
            run(BODY_CARRIER, body_items)
        # 3. pocket patches
        row_groups = np.unique(region[r][region[r] >= 0]).tolist()
        for g in row_groups:
            c = group_carrier[int(g)]
            cols = np.flatnonzero(region[r] == g).tolist()
            items = [("tuck" if front[i] == 0 else "knit", i, "f") for i in cols]
            if r % 2 == 0:  # knit the patch into the body on knit-only courses
                lo, hi = cols[0] - 1, cols[-1] + 1
                if lo >= 0 and codes[r, lo] == BODY and front[lo] == 1:
                    items.insert(0, ("tuck", lo, "f"))
                if hi < width and codes[r, hi] == BODY and front[hi] == 1:
                    items.append(("tuck", hi, "f"))
            for i in cols:
                front[i] = 1
            bring_in(c)
            run(c, items)
            back_items = []
            for i in cols:
                if tube[r, i] >= 0:
                    if not back[i]:
                        tubes.add(int(tube[r, i]))
                        back_items.append(("tuck", i, "b"))
                        back[i] = True
                    else:
                        back_items.append(("knit", i, "b"))
            run(c, back_items)
        # 4. waste
        waste = np.flatnonzero(codes[r] == WASTE).tolist()
        for c, part in ((2, [i for i in waste if i < half]), (3, [i for i in waste if i >= half])):
            if part:
                bring_in(c)
                run(c, [("tuck" if front[i] == 0 else "knit", i, "f") for i in part])
                for i in part:
                    front[i] = 2
        # patches ending on this course release their carriers
        for g in row_groups:
            if group_rows[int(g)][1] == r:
                take_out(group_carrier[int(g)])
    # finish: close the tubes, bind off the fabric, drop the rest
    closing = [i for i in range(width) if back[i]]
    if closing:
        for i in closing:
            w.op(f"xfer {needle(i, 'b')} {needle(i)}")
            front[i] = 1
        w.passes += 1
    binder = BODY_CARRIER if BODY_CARRIER in live else next(iter(sorted(live)), BODY_CARRIER)
    bring_in(binder)
    for lo, hi in _runs([front[i] == 1 for i in range(width)]):
        _bind_off(w, binder, lo, hi, direction, needle)
        after_pass(binder)
    for i in range(width):
        if front[i]:
            w.op(f"drop {needle(i)}")
    w.set_rack(0)
    for c in sorted(live):
        take_out(c)
    text = "\n".join(head + w.lines) + "\n"
    return KnitoutProgram(text=text, passes=w.passes, instructions=w.instructions, tubes=len(tubes), needle_offset=off)


def _runs(mask: list[bool]) -> list[tuple[int, int]]:
    out, start = [], None
    for i, v in enumerate([*mask, False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            out.append((start, i - 1))
            start = None
    return out


def _bind_off(w: _Writer, c: int, lo: int, hi: int, direction: dict[int, str], needle) -> None:  # type: ignore[no-untyped-def]
    """Chain bind-off of front needles lo..hi, starting from the carrier's side."""
    d = "-" if direction[c] == "+" else "+"
    order = list(range(hi, lo - 1, -1)) if d == "-" else list(range(lo, hi + 1))
    step = -1 if d == "-" else 1
    w.op(f"knit {d} {needle(order[0])} {c}")
    for i in order[:-1]:
        w.set_rack(0)
        w.op(f"xfer {needle(i)} {needle(i, 'b')}")
        w.set_rack(step)
        w.op(f"xfer {needle(i, 'b')} {needle(i + step)}")
        w.set_rack(0)
        w.op(f"knit {d} {needle(i + step)} {c}")
    w.passes += len(order)
    direction[c] = d
