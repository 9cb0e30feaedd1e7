"""A section's stitch map as a knitout program (knitout 2, CMU Textiles Lab), pure text.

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

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from core.knit.carriers import BODY_CARRIER, WASTE_LEFT, WASTE_RIGHT
from core.knit.plan import FABRIC, KNITS, WASTE, Section
from core.shell.design import MachineProfile

__all__ = ["BED_COMMENT", "YARNS", "KnitoutProgram", "bed_of", "knitout"]

YARNS = {"body": "550D spandex-polyester", "pocket": "540D UHMWPE-spandex", "waste": "water-soluble waste yarn"}
BED_COMMENT = ";knitshell bed:"
"""The comment line that names the bed a program is laid on: ``;knitshell bed: N needles a bed ...``."""


def bed_of(text: str) -> int | None:
    """The needles a bed of the program's ``;knitshell bed:`` comment, if it has one."""
    import re

    for line in text.splitlines()[:40]:
        if line.startswith(BED_COMMENT):
            found = re.match(r"\s*(\d+) needles", line[len(BED_COMMENT):])
            return int(found.group(1)) if found else None
        if line and not line.startswith(";"):
            break
    return None



Item = tuple[str, int, str]
"""One stitch of a pass: (operation, section needle, bed "f" or "b")."""


@dataclass(frozen=True)
class KnitoutProgram:
    text: str
    passes: int
    instructions: int
    tubes: int
    needle_offset: int
    """Bed needle of the section's needle 0."""


class Loop(IntEnum):
    """What a front needle holds."""

    EMPTY = 0
    FABRIC = 1
    WASTE = 2


@dataclass
class _Carriers:
    """The carriers' state: direction of each one's last pass, which are in, which still hang on
    the yarn inserting hook."""

    direction: dict[int, str] = field(default_factory=dict)
    hooked: list[int] = field(default_factory=list)
    live: set[int] = field(default_factory=set)


class _Knitter:
    """Writes one section's program course by course; one method per phase of a course."""

    def __init__(self, section: Section, machine: MachineProfile, offset: int, bed: int) -> None:
        self.section, self.machine, self.off, self.bed = section, machine, offset, bed
        self.height, self.width = section.map.shape
        self.fab = np.isin(section.map, FABRIC)
        self.lines: list[str] = []
        self.passes = 0
        self.instructions = 0
        self.rack = 0
        self.front = [Loop.EMPTY] * self.width
        self.back = [False] * self.width
        self.carriers = _Carriers()
        self.tubes: set[int] = set()
        self.zones = {z.code: z for z in section.zones}
        self.zone_last = {z.code: int(np.flatnonzero((section.map == z.code).any(axis=1))[-1]) for z in section.zones}
        region = section.region
        self.patch_rows: dict[int, tuple[int, int]] = {}
        for g in np.unique(region[region >= 0]).tolist():
            rows = np.flatnonzero((region == g).any(axis=1))
            self.patch_rows[int(g)] = (int(rows[0]), int(rows[-1]))

    # instructions -------------------------------------------------------------------------
    def op(self, line: str) -> None:
        self.lines.append(line)
        self.instructions += 1

    def set_rack(self, r: int) -> None:
        if r != self.rack:
            self.op(f"rack {r}")
            self.rack = r

    def needle(self, i: int, bed: str = "f") -> str:
        return f"{bed}{self.off + i}"

    def move(self, i: int, j: int) -> None:
        """Move the front loop of needle i onto front needle j through the back bed."""
        self.set_rack(0)
        self.op(f"xfer {self.needle(i)} {self.needle(i, 'b')}")
        self.set_rack(j - i)
        self.op(f"xfer {self.needle(i, 'b')} {self.needle(j)}")

    # carriers -----------------------------------------------------------------------------
    def bring_in(self, c: int) -> None:
        cs = self.carriers
        if c in cs.live:
            return
        for h in cs.hooked:
            self.op(f"releasehook {h}")
        cs.hooked.clear()
        self.op(f"inhook {c}")
        cs.hooked.append(c)
        cs.live.add(c)
        cs.direction[c] = "+"  # so the first pass goes leftward

    def after_pass(self, c: int) -> None:
        if c in self.carriers.hooked:
            self.op(f"releasehook {c}")
            self.carriers.hooked.remove(c)

    def take_out(self, c: int) -> None:
        self.after_pass(c)
        self.op(f"outhook {c}")
        self.carriers.live.discard(c)

    def run(self, c: int, items: list[Item]) -> None:
        """One pass of carrier c: items in rising needle order."""
        if not items:
            return
        d = "-" if self.carriers.direction[c] == "+" else "+"
        off = self.off
        self.lines.extend([f"{op} {d} {bed}{off + i} {c}" for op, i, bed in (items[::-1] if d == "-" else items)])
        self.instructions += len(items)
        self.carriers.direction[c] = d
        self.passes += 1
        self.after_pass(c)

    def bind_off(self, c: int, lo: int, hi: int) -> None:
        """Chain bind-off of front needles lo..hi, starting from the carrier's side."""
        d = "-" if self.carriers.direction[c] == "+" else "+"
        order = list(range(hi, lo - 1, -1)) if d == "-" else list(range(lo, hi + 1))
        step = -1 if d == "-" else 1
        self.op(f"knit {d} {self.needle(order[0])} {c}")
        for i in order[:-1]:
            self.move(i, i + step)
            self.set_rack(0)
            self.op(f"knit {d} {self.needle(i + step)} {c}")
        self.passes += len(order)
        self.carriers.direction[c] = d
        self.after_pass(c)

    # the phases of a course ---------------------------------------------------------------
    def close_tubes(self, r: int | None) -> None:
        """Transfer the back loops of tubes that end below course r (all of them when None)."""
        tube = self.section.tube
        closing = [i for i in range(self.width) if self.back[i] and (r is None or tube[r, i] < 0)]
        if not closing:
            return
        if r is not None:
            self.set_rack(0)
        for i in closing:
            self.op(f"xfer {self.needle(i, 'b')} {self.needle(i)}")
            self.back[i] = False
            self.front[i] = Loop.FABRIC
        self.passes += 1

    def shape(self, r: int) -> None:
        """Fabric loops on needles that leave the fabric: a narrow run moves onto the fabric beside
        it (a decrease); a wider run (the petal tip, the cut) is bound off towards the fabric."""
        row_fab, front, fabric = self.fab[r].tolist(), self.front, Loop.FABRIC
        leaving = [front[i] == fabric and not row_fab[i] for i in range(self.width)]
        for lo, hi in _runs(leaving):
            right = hi + 1 < self.width and bool(row_fab[hi + 1])
            left = lo > 0 and bool(row_fab[lo - 1])
            if hi - lo < 2 and (left or right):
                j = lo - 1 if left and not (right and hi - lo == 0 and lo >= self.width // 2) else hi + 1
                for i in range(lo, hi + 1):
                    self.move(i, j)
                    self.front[i] = Loop.EMPTY
                self.front[j] = Loop.FABRIC
                self.set_rack(0)
                self.passes += 2
            else:
                self._bind_off_run(lo, hi, left, right)

    def _bind_off_run(self, lo: int, hi: int, left: bool, right: bool) -> None:
        self.bring_in(BODY_CARRIER)
        toward = "+" if right or not left else "-"
        self.carriers.direction[BODY_CARRIER] = "-" if toward == "+" else "+"
        self.bind_off(BODY_CARRIER, lo, hi)
        end = hi if toward == "+" else lo
        if right or left:
            self.move(end, end + 1 if toward == "+" else end - 1)
            self.set_rack(0)
        else:
            self.op(f"drop {self.needle(end)}")
        for i in range(lo, hi + 1):
            self.front[i] = Loop.EMPTY

    def drop_waste(self, r: int) -> None:
        """Waste loops under new fabric are dropped (the waste yarn is dissolved anyway)."""
        front, waste, row_fab = self.front, Loop.WASTE, self.fab[r].tolist()
        under = [i for i in range(self.width) if front[i] == waste and row_fab[i]]
        if not under:
            return
        for i in under:
            self.op(f"drop {self.needle(i)}")
            self.front[i] = Loop.EMPTY
        self.passes += 1

    def body(self, r: int) -> None:
        """The membrane's knit: the body's (or a zone's) carrier knits its stitches of the course. Piquet lacoste:
        knit-only courses alternate with courses where every other needle tucks; a zone in single jersey knits
        only. A zone's carrier leaves after the zone's last course in the section."""
        row = self.section.map[r]
        for code in (c for c in KNITS if (row == c).any()):
            zone = self.zones.get(code)
            carrier = BODY_CARRIER if zone is None else zone.carrier
            lacoste = zone is None or zone.stitch == "piquet_lacoste"
            tuck_parity = {1: 0, 3: 1}.get(r % 4) if lacoste else None
            items: list[Item] = []
            front, empty, fabric = self.front, Loop.EMPTY, Loop.FABRIC
            for i in np.flatnonzero(row == code).tolist():
                tuck = front[i] == empty or (tuck_parity is not None and i % 2 == tuck_parity)
                items.append(("tuck" if tuck else "knit", i, "f"))
                front[i] = fabric
            self.bring_in(carrier)
            self.run(carrier, items)

    def zones_done(self, r: int) -> None:
        for code, last in self.zone_last.items():
            if last == r and self.zones[code].carrier in self.carriers.live:
                self.take_out(self.zones[code].carrier)

    def pockets(self, r: int, patches: list[int]) -> None:
        """Each patch: its front layer knitted into the body, then the pocket's back layer (a tube)."""
        codes, region, tube = self.section.map, self.section.region, self.section.tube
        for g in patches:
            c = self.section.patch_carriers[g]
            cols = np.flatnonzero(region[r] == g).tolist()
            items: list[Item] = [("tuck" if self.front[i] == Loop.EMPTY else "knit", i, "f") for i in cols]
            if r % 2 == 0:  # knit the patch into the body on knit-only courses
                lo, hi = cols[0] - 1, cols[-1] + 1
                if lo >= 0 and codes[r, lo] in KNITS and self.front[lo] == Loop.FABRIC:
                    items.insert(0, ("tuck", lo, "f"))
                if hi < self.width and codes[r, hi] in KNITS and self.front[hi] == Loop.FABRIC:
                    items.append(("tuck", hi, "f"))
            for i in cols:
                self.front[i] = Loop.FABRIC
            self.bring_in(c)
            self.run(c, items)
            back_items: list[Item] = []
            for i in cols:
                if tube[r, i] < 0:
                    continue
                back_items.append(("knit" if self.back[i] else "tuck", i, "b"))
                if not self.back[i]:
                    self.tubes.add(int(tube[r, i]))
                    self.back[i] = True
            self.run(c, back_items)

    def waste(self, r: int) -> None:
        """A left and a right carrier knit the waste stitches."""
        waste = np.flatnonzero(self.section.map[r] == WASTE).tolist()
        half = self.width // 2
        for c, part in ((WASTE_LEFT, [i for i in waste if i < half]), (WASTE_RIGHT, [i for i in waste if i >= half])):
            if part:
                self.bring_in(c)
                self.run(c, [("tuck" if self.front[i] == Loop.EMPTY else "knit", i, "f") for i in part])
                for i in part:
                    self.front[i] = Loop.WASTE

    def course(self, r: int) -> None:
        self.close_tubes(r)
        self.shape(r)
        self.drop_waste(r)
        self.body(r)
        region = self.section.region
        patches = [int(g) for g in np.unique(region[r][region[r] >= 0]).tolist()]
        self.pockets(r, patches)
        self.waste(r)
        for g in patches:  # patches ending on this course release their carriers
            if self.patch_rows[g][1] == r:
                self.take_out(self.section.patch_carriers[g])
        self.zones_done(r)

    def finish(self) -> None:
        """Close the tubes, bind off the fabric, drop the rest, take every carrier out."""
        self.close_tubes(None)
        live = self.carriers.live
        binder = BODY_CARRIER if BODY_CARRIER in live else next(iter(sorted(live)), BODY_CARRIER)
        self.bring_in(binder)
        for lo, hi in _runs([self.front[i] == Loop.FABRIC for i in range(self.width)]):
            self.bind_off(binder, lo, hi)
        for i in range(self.width):
            if self.front[i]:
                self.op(f"drop {self.needle(i)}")
        self.set_rack(0)
        for c in sorted(live):
            self.take_out(c)

    def header(self, title: str) -> list[str]:
        m, s = self.machine, self.section
        head = [";!knitout-2", ";;Machine: SWG091N2", f";;Gauge: {m.gauge}",
                ";;Carriers: " + " ".join(str(c) for c in range(1, m.carriers + 1)), ";;Position: Center"]
        zones = {z.key: z for z in s.zones}
        # the yarn field is "size-plies colour" (knitout spec): the profile's deniers, the knits' plies (whole ends),
        # the colour naming the role in one word of letters and digits (knitout-interpreter refuses "zone-1")
        ends = {k: max(1, round(s.plies.get(k, 1.0))) for k in ("body", "pocket")}
        header = {"body": f"{m.body_denier:g}-{ends['body']} body",
                  "pocket": f"{m.pocket_denier:g}-{ends['pocket']} pocket", "waste": f"{m.waste_denier:g}-1 waste",
                  **{k: f"{z.denier:g}-{max(1, round(z.plies))} zone{z.index + 1}" for k, z in zones.items()}}
        named = {**YARNS, **{k: z.label for k, z in zones.items()}}
        head += [f";;Yarn-{c}: {header[yarn]}" for c, yarn in sorted(s.carriers.items())]
        head += [f";carrier {c}: {named[yarn]}" for c, yarn in sorted(s.carriers.items())]
        last = self.off + self.width - 1
        # knitout has no header for the bed's width (knitout-interpreter refuses a ";;Width:" line): it is said in
        # a comment line of its own, which `knitshell knitcheck` reads
        return head + [f";knitshell section {s.name}" + (f" of {title}" if title else ""),
                       f"{BED_COMMENT} {self.bed} needles a bed (Shima Seiki MACH2XS {m.gauge}G); this program uses "
                       f"needles {self.off}..{last}; check it on a bed that wide: knitshell knitcheck FILE.k",
                       f";{self.width} needles x {self.height} courses, bed needles {self.off}..{last}"]


def knitout(section: Section, machine: MachineProfile, *, title: str = "", bed: int | None = None) -> KnitoutProgram:
    """The knitout program of one section, centred on a bed of ``bed`` needles (default: the
    profile's ``needle_count``); ValueError when it does not fit."""
    m = machine
    width = section.map.shape[1]
    bed = m.needle_count if bed is None else bed
    if width > bed - 2 * m.edge_needles:
        raise ValueError(f"{section.name}: {width} needles exceed the bed ({bed} - 2 x {m.edge_needles} edge needles)")
    k = _Knitter(section, m, max(m.edge_needles, (bed - width) // 2), bed)
    for r in range(k.height):
        k.course(r)
    k.finish()
    text = "\n".join(k.header(title) + k.lines) + "\n"
    return KnitoutProgram(text=text, passes=k.passes, instructions=k.instructions, tubes=len(k.tubes),
                          needle_offset=k.off)


def _runs(mask: list[bool]) -> list[tuple[int, int]]:
    out, start = [], None
    for i, v in enumerate([*mask, False]):
        if v and start is None:
            start = i
        elif not v and start is not None:
            out.append((start, i - 1))
            start = None
    return out
