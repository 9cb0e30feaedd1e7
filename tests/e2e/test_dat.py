"""Shima DAT through knitout-to-dat-python 0.0.4 in its own environment (.venv-dat, built by
``make test``): a small section converts, and the raster is read back by the DAT layout (a 0x600
byte header and palette, then per raster row (colour, run) byte pairs; the converter writes the
format, knitshell only reads it) and shipped only if it holds the program's knits. A section
wider than the converter's 540-needle bed is reported as not convertible, naming both widths."""

from __future__ import annotations

import struct

import numpy as np

from core.shell.design import Design
from core.shell.presets import PRESETS, preset
from service.export.bundle import export_shell
from tests.e2e.test_knitout import COARSE, SMALL

KNIT_FRONT, KNIT_BACK, TUCK_FRONT, TUCK_BACK = 51, 52, 11, 12  # the converter's pixel codes


def decode(dat: bytes) -> np.ndarray:
    x_min, y_min, x_max, y_max = struct.unpack_from("<4H", dat, 0)
    width, height = x_max - x_min + 1, y_max - y_min + 1
    data = dat[0x600:]
    rows, row, k = [], [], 0
    while len(rows) < height:
        colour, run = data[k], data[k + 1]
        k += 2
        row += [colour] * run
        if len(row) >= width:
            assert len(row) == width
            rows.append(row)
            row = []
    return np.array(rows, dtype=np.uint8)


def test_dat_is_read_back_and_never_shipped_without_the_stitches() -> None:
    """The converter runs on a small section; the DAT it writes is decoded here (by the layout
    above, not knitshell's reader) and must hold the program's knits to be shipped."""
    design = Design(**{**PRESETS["pavilion-2019-linear"], **SMALL, "machine": COARSE})
    result = export_shell(design, {"dat", "knitout"}, sections={"petal-1"}, validate=False)
    report = result.manifest["dat"]["sections"]["petal-1"]
    program = result.files["petal-1.k"].decode()
    knits = sum(1 for ln in program.splitlines() if ln.startswith("knit "))
    assert report["status"] in ("written", "rejected"), report
    if report["status"] == "written":
        raster = decode(result.files["petal-1.dat"])
        counts = np.bincount(raster.ravel(), minlength=256)
        assert counts[KNIT_FRONT] + counts[KNIT_BACK] >= knits > 0
    else:  # knitout-to-dat-python 0.0.4 today: its raster lost the passes, and says how many
        assert "petal-1.dat" not in result.files
        assert f"for the program's {knits} knits" in report["reason"]
        pixels = int(report["reason"].split(" holds ")[1].split()[0])
        assert pixels < knits and report["bytes"] > 0x600


def test_sections_wider_than_the_converter_bed_are_reported() -> None:
    result = export_shell(preset("pavilion-2019-linear"), {"dat"}, sections={"petal-1-upper"}, validate=False)
    report = result.manifest["dat"]["sections"]["petal-1-upper"]
    assert report["status"] == "not possible"
    assert "1091 needles" in report["reason"] and "540" in report["reason"]
    assert not any(name.endswith(".dat") for name in result.files)
    # and says which converter to use instead
    assert "knitout-backend-swg" in result.manifest["dat"]["otherwise"] and "KnitPaint" in result.manifest["dat"][
        "otherwise"]
