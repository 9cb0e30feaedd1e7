"""Every exported knitout program runs on the independent interpreter (knitout-interpreter 0.1.8)
on a machine as wide as the profile, with no error; the tubes in the program, counted here by
reading the program itself, are the strut ends.

The interpreter runs about 3,000 instructions a second, so these use small programs: the 1:10
study model (a full-size section holds about 2.9 million instructions: see the README), a
coarse-gauge profile, both outside options, and seeded random fabricable designs.
"""

from __future__ import annotations

import numpy as np
import pytest

from core.knit.knitout import knitout
from core.knit.plan import knit_plan
from core.shell.design import Design
from core.shell.evaluation import Compute, evaluate
from core.shell.pattern import strut_pattern
from core.shell.presets import PRESETS, preset
from service.export.knitcheck import validate_programs

COARSE = {"gauge": 5, "needle_count": 360, "edge_needles": 4, "wale_width": 0.0046, "course_height": 0.004,
          "pocket_wale_width": 0.005, "pocket_course_height": 0.0045, "bed_width": 1.25,
          "pocket_clearance": 0.01, "reinforcement_margin": 0.006}
SMALL = {"n_petals": 3, "rows": 2, "columns": 1, "row_spacing": 0.35, "column_spacing": 0.2, "stagger": 0.0,
         "column_offset": 0.0, "cross_angle": 0.0, "hub_radius": 0.3, "petal_length": 0.9, "petal_base_width": 0.45,
         "petal_tip_width": 0.5, "course_strut_length": 0.6, "wale_strut_lengths": (0.9,), "course_stretch": 2.0,
         "wale_stretch": 2.0}


class _BackPieces:
    """Connected pieces of back-bed fabric (union-find over the passes that made them)."""

    def __init__(self) -> None:
        self.held: dict[int, int] = {}  # back needle -> piece
        self.parent: list[int] = []

    def root(self, i: int) -> int:
        while self.parent[i] != i:
            i = self.parent[i]
        return i

    def add_pass(self, needles: list[int]) -> None:
        """A back pass joins the piece of any back loop it lands beside, or starts a piece."""
        if not needles:
            return
        touching = {self.root(self.held[n + d]) for n in needles for d in (-1, 0, 1) if n + d in self.held}
        piece = min(touching) if touching else len(self.parent)
        if not touching:
            self.parent.append(piece)
        for t in touching:
            self.parent[t] = piece
        for n in needles:
            self.held[n] = piece

    def count(self) -> int:
        return len({self.root(i) for i in range(len(self.parent))})


def tubes_in_program(text: str) -> int:
    """Tubes in a knitout program: back-bed fabric that starts on empty needles, as connected
    pieces. A back pass (consecutive back-bed stitches of one carrier in one direction) joins
    the piece of any back loop it lands beside; a pass that touches no held back loop starts one."""
    pieces = _BackPieces()
    current: list[int] = []
    key = None
    for parts in (line.split() for line in text.splitlines()):
        if not parts or parts[0].startswith(";"):
            continue
        if parts[0] in ("knit", "tuck") and parts[2].startswith("b"):
            k = (parts[3], parts[1])
            if k != key:
                pieces.add_pass(current)
                current = []
                key = k
            current.append(int(parts[2][1:]))
            continue
        pieces.add_pass(current)
        current, key = [], None
        if parts[0] in ("xfer", "drop") and parts[1].startswith("b"):
            pieces.held.pop(int(parts[1][1:]), None)
    pieces.add_pass(current)
    return pieces.count()


def _check(design: Design, sections: int | None = None) -> None:
    pattern = strut_pattern(design)
    plan = knit_plan(pattern, design)
    chosen = plan.sections if sections is None else plan.sections[:sections]
    programs = {s.name: knitout(s, design.machine) for s in chosen}
    for s in chosen:
        text = programs[s.name].text
        assert text.startswith(";!knitout-2\n") and ";;Carriers:" in text and "\r" not in text
        # every tube the plan holds is knitted, and the program holds exactly those
        assert tubes_in_program(text) == len(np.unique(s.tube[s.tube >= 0])) == programs[s.name].tubes
    report = validate_programs({k: p.text for k, p in programs.items()}, design.machine.needle_count, processes=2)
    for name, r in report["programs"].items():
        assert r["ok"], f"{name}: {r['error']}"
        assert r["carriage_passes"] > 0
        lo, hi = r["needles_used"]
        assert design.machine.edge_needles <= lo <= hi < design.machine.needle_count - design.machine.edge_needles
    assert report["status"] == "passed"
    if sections is None:  # the whole shell: one tube per strut end
        assert sum(programs[s.name].tubes for s in chosen) >= 2 * pattern.n_struts


@pytest.mark.slow
def test_study_model_knits_on_the_interpreter() -> None:
    _check(preset("study-1-10"))


@pytest.mark.slow
def test_coarse_gauge_pavilion_petal_with_shaping() -> None:
    """The pavilion layout at full size on a 5-gauge profile, shaped (no waste yarn): increases
    through the hub triangle, the chain bind-off at the tip and the cut, pockets near the edges."""
    design = Design(**{**PRESETS["pavilion-2019-linear"], **SMALL,
                       "machine": {**COARSE, "outside": "shaping"}})
    _check(design, sections=1)


@pytest.mark.slow
def test_small_shell_in_waste_yarn() -> None:
    design = Design(**{**PRESETS["pavilion-2019-linear"], **SMALL, "machine": COARSE})
    _check(design)


@pytest.mark.slow
def test_random_fabricable_designs_knit() -> None:
    """Seeded random variations of the small shell: the first two that are fabricable."""
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(200):
        values = {"row_spacing": rng.uniform(0.3, 0.45), "column_spacing": rng.uniform(0.1, 0.3),
                  "cross_angle": rng.uniform(-20, 20), "course_stretch": rng.uniform(1.7, 2.4),
                  "wale_stretch": rng.uniform(1.7, 2.4), "petal_tip_width": rng.uniform(0.45, 0.6)}
        try:
            design = Design(**{**PRESETS["pavilion-2019-linear"], **SMALL, **values,
                               "machine": {**COARSE, "outside": ("shaping", "waste_yarn")[found % 2]}})
        except ValueError:
            continue
        if not evaluate(design, compute=Compute.FABRICATION).metrics["fabricable"]:
            continue
        _check(design, sections=1)
        found += 1
        if found == 2:
            break
    assert found == 2


ZONES = [{"start": 0.0, "end": 0.3, "knit": {"plies": 2.0}, "yarn": "body yarn doubled"},
         {"start": 0.5, "end": 0.8, "knit": {}, "stitch": "single_jersey", "denier": 300.0, "yarn": "fine yarn"}]


@pytest.mark.slow
def test_knit_zones_change_yarn_between_courses_on_the_interpreter() -> None:
    """Two knit zones (the body yarn doubled in piquet lacoste, a finer yarn in single jersey), each on its own
    carrier, brought in for its band's first course and out after its last; the interpreter runs the program, and
    the program's stitches of each zone carrier are the plan's zone stitches."""
    design = Design(**{**PRESETS["pavilion-2019"], **SMALL, "machine": COARSE, "knit_zones": ZONES})
    section = knit_plan(strut_pattern(design), design).sections[0]
    counts = section.counts()
    assert section.carriers[6] == "zone-1" and section.carriers[7] == "zone-2" and counts["zone-1"] > 0
    text = knitout(section, design.machine).text
    assert ";;Yarn-6: 550-2 zone1" in text and ";;Yarn-7: 300-1 zone2" in text
    for carrier, key in ((6, "zone-1"), (7, "zone-2")):
        lines = [line.split() for line in text.splitlines() if line and not line.startswith(";")]
        front = [p for p in lines if p[0] in ("knit", "tuck") and p[-1] == str(carrier) and p[2].startswith("f")]
        assert len(front) == counts[key]  # every zone stitch, in no other carrier (the pockets tuck on top)
        assert sum(p == ["inhook", str(carrier)] for p in lines) == 1
        assert sum(p == ["outhook", str(carrier)] for p in lines) == 1
    def tucks(carrier: int) -> float:
        ops = [line.split()[0] for line in text.splitlines()
               if line.startswith(("knit", "tuck")) and line.endswith(f" f{line.split()[2][1:]} {carrier}")]
        return ops.count("tuck") / len(ops)

    # piquet lacoste tucks every other needle on every other course (a quarter); single jersey only casts on the
    # needles the widening petal adds
    assert tucks(6) > 0.2 and tucks(7) < 0.05, (tucks(6), tucks(7))
    _check(design, sections=1)


@pytest.mark.slow
def test_four_petal_preset_on_a_three_gauge_profile() -> None:
    """A full-size preset, its first section, on a 3-gauge profile (8 mm wales) so the
    interpreter's run stays short; the pavilion's own full-size sections are checked by
    ``knitshell export --validate`` (about a quarter of an hour each: see the README)."""
    coarse = {**COARSE, "gauge": 3, "needle_count": 200, "wale_width": 0.0080, "course_height": 0.0070,
              "pocket_wale_width": 0.0085, "pocket_course_height": 0.0075}
    design = Design(**{**PRESETS["four-petal"], "machine": coarse})
    _check(design, sections=1)


@pytest.mark.slow
def test_a_program_names_its_bed_and_knitcheck_runs_it_there(tmp_path) -> None:
    """The bed a program is laid on is in its header comment; ``knitshell knitcheck`` reads it and runs the
    program on a bed that wide (passes); on a bed narrower than the needles it uses, the interpreter refuses the
    first needle off the bed and the command exits 1 naming it."""
    import json
    import subprocess
    import sys

    from core.knit.knitout import bed_of
    from tests.support.processes import ROOT

    design = Design(**{**SMALL, "machine": COARSE})
    section = knit_plan(strut_pattern(design), design).sections[0]
    program = knitout(section, design.machine)
    assert f";knitshell bed: {COARSE['needle_count']} needles a bed" in program.text
    assert bed_of(program.text) == COARSE["needle_count"]
    path = tmp_path / f"{section.name}.k"
    path.write_text(program.text)

    def knitcheck(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "service.cli", "knitcheck", str(path), "--json", *args],
                              cwd=ROOT, capture_output=True, text=True, timeout=600)

    ok = knitcheck()
    assert ok.returncode == 0, ok.stderr
    verdict = json.loads(ok.stdout)
    assert verdict["status"] == "passed" and verdict["needles"] == {path.name: COARSE["needle_count"]}
    assert "on a 360-needle bed" in ok.stderr
    last = program.needle_offset + section.map.shape[1] - 1
    narrow = knitcheck("--needles", str(last))  # one needle short of the rightmost the program knits on
    assert narrow.returncode == 1, narrow.stdout
    error = json.loads(narrow.stdout)["programs"][path.name]["error"]
    assert f"is not on the Front[0:{last}]" in error, error
