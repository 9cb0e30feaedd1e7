"""Shima Seiki DAT through knitout-to-dat-python 0.0.4, in its own environment.

The converter works only with one exact, older set of versions (knitout-interpreter 0.1.2,
virtual-knitting-machine 0.0.22, knit-graphs 0.0.11, parglare 0.19.0) that cannot share an
environment with the interpreter the export is checked on (0.1.8), so it lives in ``.venv-dat``
(``make dat-env``; ``make run`` and ``make test`` build it) and runs as a subprocess. It assumes a
540-needle bed: a section wider than that (every full-size pavilion section is 1,091 needles)
cannot be converted, and the manifest says so.

Every DAT is read back (``dat_raster``: a 0x600-byte header and palette, then per raster row
(colour, run) byte pairs, as the converter writes them) and rejected when its raster holds fewer
knit pixels (51 front, 52 back) than the program has knits. With 0.0.4 that is every program
tried here: it writes its own start-up and finishing courses and the option columns, but the
rows of the program's own passes come out empty.
"""

from __future__ import annotations

import os
import struct
import subprocess
import tempfile
from pathlib import Path

__all__ = ["DAT_BED", "DAT_PINS", "DatError", "dat_knit_pixels", "dat_python", "dat_raster", "knitout_to_dat"]

DAT_BED = 540
DAT_PINS = ("knitout-to-dat-python==0.0.4", "knitout-interpreter==0.1.2", "virtual-knitting-machine==0.0.22",
            "knit-graphs==0.0.11", "parglare==0.19.0")
ROOT = Path(__file__).resolve().parents[2]

# the same Python 3.11 protocol-check cache as service/export/knitcheck.py: it changes no verdict
_PRELUDE = ("import functools, typing, sys\n"
            "typing._get_protocol_attrs = functools.lru_cache(maxsize=None)(typing._get_protocol_attrs)\n")
_TO_DAT = _PRELUDE + ("from knitout_to_dat_python.knitout_to_dat import knitout_to_dat\n"
                      "knitout_to_dat(sys.argv[1], sys.argv[2])\n")


class DatError(RuntimeError):
    pass


def dat_python() -> str | None:
    """The isolated environment's interpreter: ``KNITSHELL_DAT_PYTHON`` or ``.venv-dat``."""
    configured = os.environ.get("KNITSHELL_DAT_PYTHON")
    if configured:
        return configured
    local = ROOT / ".venv-dat" / "bin" / "python"
    return str(local) if local.exists() else None


def _run(script: str, source: bytes, src_name: str, dst_name: str, timeout: float) -> bytes:
    python = dat_python()
    if python is None:
        raise DatError("the DAT converter's environment is missing: run `make dat-env` "
                       "(or set KNITSHELL_DAT_PYTHON)")
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = os.path.join(tmp, src_name), os.path.join(tmp, dst_name)
        with open(src, "wb") as fh:
            fh.write(source)
        done = subprocess.run([python, "-c", script, src, dst], capture_output=True, text=True, timeout=timeout,
                              cwd=tmp)
        if done.returncode != 0 or not os.path.exists(dst):
            tail = (done.stderr or done.stdout).strip().splitlines()[-3:]
            raise DatError("knitout-to-dat-python failed: " + " | ".join(tail))
        with open(dst, "rb") as fh:
            return fh.read()


def knitout_to_dat(text: str, timeout: float = 1800.0) -> bytes:
    return _run(_TO_DAT, text.encode(), "program.k", "program.dat", timeout)


def dat_raster(dat: bytes) -> list[bytes]:
    """The raster rows of a DAT (header: x-min, y-min, x-max, y-max as little-endian u16)."""
    x_min, y_min, x_max, y_max = struct.unpack_from("<4H", dat, 0)
    width, height = x_max - x_min + 1, y_max - y_min + 1
    rows: list[bytes] = []
    row = bytearray()
    k = 0x600
    while len(rows) < height and k + 1 < len(dat):
        row += bytes([dat[k]]) * dat[k + 1]
        k += 2
        if len(row) >= width:
            rows.append(bytes(row[:width]))
            row = bytearray()
    return rows


def dat_knit_pixels(dat: bytes) -> int:
    return sum(r.count(51) + r.count(52) for r in dat_raster(dat))
