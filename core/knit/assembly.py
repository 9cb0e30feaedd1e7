"""The assembly package (paper Sec. 4.1-4.2): cut list, footings, insertion order, plan.

- ``struts.csv``: the cut list: one row per strut length (id, kind, length, count), each strut
  longer than ``transport_length`` cut into two equal segments joined by an inner sleeve (the
  pavilion's 14 mm carbon tubes were all cut in two), two end caps a strut;
- ``footings.csv``: where each foot stands (form-found positions, m) and its strut;
- ``insertion-order.csv``: the crew's order: the membrane lies flat, units are inserted innermost
  first (row by row from the hub out), in each ring the course-wise struts before the wale-wise
  ones (the wale-wise curvature is larger), petal by petal;
- ``assembly.png``: the flat plan numbered in insertion order.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.shell.pattern import COURSE, StrutPattern
from core.types import FloatArray

__all__ = ["AssemblyOptions", "CutLength", "assembly_png", "cut_list", "footings_csv", "insertion_order",
           "insertion_order_csv", "strut_letters", "strut_records", "struts_csv"]


@dataclass(frozen=True)
class AssemblyOptions:
    transport_length: float = 0.8
    """Longest piece that travels whole, m (0.8 m splits every pavilion strut, as the paper did)."""
    sleeve_length: float = 0.1
    """Inner sleeve joining two segments, m (not published)."""
    end_caps: int = 2


def _csv(rows: list[list[object]]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


@dataclass(frozen=True)
class CutLength:
    """One line of the cut list: the struts of one kind and length, under one letter."""

    letter: str
    kind: str
    length: float
    struts: tuple[int, ...]


def cut_list(pattern: StrutPattern) -> list[CutLength]:
    """The struts grouped by kind and length (to 0.1 mm), lettered A, B, ... in order of kind then length."""
    keys = sorted({(int(k), round(float(length), 4)) for k, length in zip(pattern.kind, pattern.physical_length,
                                                                         strict=True)})
    out = []
    for n, (kind, length) in enumerate(keys):
        members = tuple(s for s in range(pattern.n_struts)
                        if pattern.kind[s] == kind and round(float(pattern.physical_length[s]), 4) == length)
        out.append(CutLength(chr(ord("A") + n) if n < 26 else f"L{n}", "course" if kind == COURSE else "wale",
                             length, members))
    return out


def strut_letters(pattern: StrutPattern) -> list[str]:
    """Each strut's cut-list letter."""
    letters = [""] * pattern.n_struts
    for line in cut_list(pattern):
        for s in line.struts:
            letters[s] = line.letter
    return letters


def strut_records(pattern: StrutPattern, forces: FloatArray | None = None, utilization: FloatArray | None = None,
                  pocket_sections: list[tuple[int, str]] | None = None, sketch: bool = False
                  ) -> list[dict[str, str | int | float | None]]:
    """Each strut as a designer's tools label it: its id, kind, unit (petal, row, column), cut-list letter and
    length, the knit sections its pockets are in (``pocket_sections``: (strut, section) per pocket), its axial
    force in the form (``force_N``, compression negative; ``force_sketch`` for the linear sketch model, whose
    stiffnesses are abstract: the forces compare struts, they are not newtons) and its largest utilization
    over the load cases that stand (None: not computed, or no case stands)."""
    force_key = "force_sketch" if sketch else "force_N"
    letters = strut_letters(pattern)
    where: dict[int, list[str]] = {}
    for strut, section in pocket_sections or []:
        if section and section not in where.setdefault(strut, []):
            where[strut].append(section)
    out: list[dict[str, str | int | float | None]] = []
    for k in range(pattern.n_struts):
        p, r, c = int(pattern.petal[k]) + 1, int(pattern.row[k]) + 1, int(pattern.column[k]) + 1
        out.append({"strut": k, "kind": "course" if pattern.kind[k] == COURSE else "wale",
                    "unit": f"P{p}-R{r}-C{c}", "petal": p, "row": r, "column": c, "cut": letters[k],
                    "length_m": round(float(pattern.physical_length[k]), 4),
                    "section": " ".join(where.get(k, [])) or None,
                    force_key: None if forces is None else round(float(forces[k]), 3),
                    "utilization": None if utilization is None else round(float(utilization[k]), 4)})
    return out


def struts_csv(pattern: StrutPattern, options: AssemblyOptions = AssemblyOptions()) -> str:
    rows: list[list[object]] = [["id", "kind", "length_m", "count", "segments", "segment_length_m",
                                 "sleeves", "sleeve_length_m", "end_caps", "struts"]]
    for line in cut_list(pattern):
        length, members = line.length, line.struts
        split = length > options.transport_length
        rows.append([line.letter, line.kind, f"{length:.4f}", len(members), 2 if split else 1,
                     f"{length / (2 if split else 1):.4f}", len(members) if split else 0,
                     f"{options.sleeve_length:.3f}" if split else "", options.end_caps * len(members),
                     " ".join(str(s) for s in members)])
    return _csv(rows)


def footings_csv(pattern: StrutPattern, nodes: FloatArray) -> str:
    rows: list[list[object]] = [["foot", "strut_end", "strut", "petal", "x_m", "y_m", "z_m", "azimuth_deg"]]
    for k, e in enumerate(pattern.feet):
        x, y, z = nodes[e]
        rows.append([k + 1, int(e), int(e // 2), int(pattern.end_petal[e]) + 1, f"{x:.4f}", f"{y:.4f}",
                     f"{z:.4f}", f"{np.degrees(np.arctan2(y, x)) % 360:.2f}"])
    return _csv(rows)


FirstKind = Callable[[int, int], str]
"""(row, column) -> 'course' or 'wale': the strut of that unit inserted first (Design.first_kind)."""


def _course_first(row: int, column: int) -> str:
    return "course"


def insertion_order(pattern: StrutPattern, first_kind: FirstKind = _course_first) -> list[int]:
    """Strut indices in the order the crew inserts them: the innermost units first (paper Sec. 4.3),
    in each unit the strut the design puts on the membrane side first (the shell model's contacts
    read the same ``first_kind``)."""
    def first(s: int) -> int:
        kind = COURSE if first_kind(int(pattern.row[s]), int(pattern.column[s])) == "course" else 1 - COURSE
        return int(pattern.kind[s] != kind)

    return sorted(range(pattern.n_struts), key=lambda s: (int(pattern.row[s]), first(s),
                                                          int(pattern.petal[s]), int(pattern.column[s])))


def insertion_order_csv(pattern: StrutPattern, first_kind: FirstKind = _course_first) -> str:
    rows: list[list[object]] = [["step", "strut", "kind", "petal", "row", "column", "length_m", "pockets"]]
    for step, s in enumerate(insertion_order(pattern, first_kind), start=1):
        rows.append([step, s, "course" if pattern.kind[s] == COURSE else "wale", int(pattern.petal[s]) + 1,
                     int(pattern.row[s]) + 1, int(pattern.column[s]) + 1, f"{pattern.physical_length[s]:.4f}",
                     f"{2 * s} {2 * s + 1}"])
    return _csv(rows)


def assembly_png(pattern: StrutPattern, title: str = "", first_kind: FirstKind = _course_first) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    order = insertion_order(pattern, first_kind)
    step = {s: k + 1 for k, s in enumerate(order)}
    fig, ax = plt.subplots(figsize=(10, 10))
    for o in pattern.outlines:
        ax.fill(*np.r_[o, o[:1]].T, color="#f3e9d2", ec="0.4")
    cmap = matplotlib.colormaps["plasma"]
    for s in range(pattern.n_struts):
        a, b = pattern.ends[2 * s], pattern.ends[2 * s + 1]
        colour = cmap(0.85 * step[s] / len(order))
        ax.plot(*np.c_[a, b], color=colour, lw=2.5 if pattern.kind[s] == COURSE else 1.8,
                ls="-" if pattern.kind[s] == COURSE else "--")
        mid = a + (0.3 if pattern.kind[s] == COURSE else 0.7) * (b - a)  # crossing struts share a midpoint
        ax.text(mid[0], mid[1], str(step[s]), fontsize=7, ha="center", va="center",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": colour, "lw": 0.8})
    feet = pattern.ends[pattern.feet]
    ax.scatter(feet[:, 0], feet[:, 1], marker="^", s=60, color="red", zorder=4, label="footing ends")
    ax.set_aspect("equal")
    ax.set_xlabel("m")
    ax.legend(loc="upper right")
    ax.set_title(title or "insertion order: innermost first, course-wise (solid) before wale-wise (dashed)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()
