"""Export a shell (CLI and API): core's files, the independent knitout check, the zip bundle."""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

from core.knit.export import FORMATS, export_files, knitout_for_bed
from core.shell.design import Design
from service.export.datconvert import DAT_BED, DatError, dat_knit_pixels, knitout_to_dat
from service.export.knitcheck import validate_programs

__all__ = ["ALL_FORMATS", "ExportResult", "export_shell", "zip_bundle"]

ALL_FORMATS = (*FORMATS, "dat")


class ExportResult:
    def __init__(self, files: dict[str, bytes], manifest: dict[str, Any]) -> None:
        self.files = files
        self.manifest = manifest

    @property
    def validation(self) -> dict[str, Any]:
        return self.manifest.get("validation", {"status": "not run"})


def export_shell(design: Design, formats: set[str] | None = None, *, sections: set[str] | None = None,
                 validate: bool | None = None, max_validate_instructions: int = 2_000_000,
                 name: str = "shell", processes: int | None = None) -> ExportResult:
    """Files and manifest; ``validate`` True runs every exported program on the interpreter, None
    runs it when the programs hold at most ``max_validate_instructions`` in all (the interpreter
    runs about 3,000 a second), False never. The outcome lands in the manifest."""
    formats = set(FORMATS) if formats is None else set(formats)
    want_dat = "dat" in formats
    core_formats = formats - {"dat"}
    files, manifest = export_files(design, core_formats, sections=sections, name=name) if core_formats else ({}, {})
    if want_dat:
        manifest["dat"] = _dat(design, sections, name, files)
        if "manifest.json" in files:
            files["manifest.json"] = json.dumps(manifest, indent=1).encode()
    programs = {k: v.decode() for k, v in files.items() if k.endswith(".k")}
    if programs:
        size = sum(s.get("knitout", {}).get("instructions", 0) for s in manifest.get("sections", []))
        if validate or (validate is None and size <= max_validate_instructions):
            manifest["validation"] = validate_programs(programs, design.machine.needle_count, processes=processes)
        else:
            manifest["validation"] = {
                "status": "skipped",
                "reason": f"{size} knitout instructions exceed the check limit of {max_validate_instructions} "
                          "(the interpreter runs about 3,000 a second); run `knitshell export --validate`"}
        if "manifest.json" in files:
            files["manifest.json"] = json.dumps(manifest, indent=1).encode()
    return ExportResult(files, manifest)


def _dat(design: Design, sections: set[str] | None, name: str, files: dict[str, bytes]) -> dict[str, Any]:
    """Convert each section to DAT (knitout-to-dat-python, 540-needle bed) where it fits."""
    report: dict[str, Any] = {"converter": "knitout-to-dat-python 0.0.4 (its own environment)", "bed": DAT_BED,
                              "sections": {}}
    for sec, program in knitout_for_bed(design, DAT_BED, sections, name).items():
        if isinstance(program, str):
            report["sections"][sec] = {"status": "not possible", "reason": f"{program}: the converter assumes a "
                                       f"{DAT_BED}-needle machine"}
            continue
        try:
            dat = knitout_to_dat(program.text)
        except DatError as exc:
            report["sections"][sec] = {"status": "failed", "reason": str(exc)}
            continue
        # read the raster back: a DAT that lost the program's stitches is not shipped
        knits = sum(1 for line in program.text.splitlines() if line.startswith("knit "))
        pixels = dat_knit_pixels(dat)
        if pixels < knits:
            report["sections"][sec] = {
                "status": "rejected", "bytes": len(dat),
                "reason": f"the converter's raster holds {pixels} knit pixels for the program's {knits} knits "
                          "(read back by the DAT layout): it dropped the program's passes"}
            continue
        files[f"{sec}.dat"] = dat
        report["sections"][sec] = {"status": "written", "file": f"{sec}.dat", "bytes": len(dat)}
    return report


def zip_bundle(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name in sorted(files):
            zf.writestr(name, files[name])
    return buf.getvalue()
