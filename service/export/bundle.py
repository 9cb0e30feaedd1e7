"""Export a shell (CLI and API): core's files, the independent knitout check, the zip bundle."""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from core.knit.export import FORMATS, GEOMETRY, NEEDS_FORM, export_files, knitout_for_bed
from core.shell.design import Design
from service.export.datconvert import DAT_BED, DatError, dat_knit_pixels, knitout_to_dat
from service.export.knitcheck import validate_programs

__all__ = ["ALL_FORMATS", "MEDIA", "REQUEST_FORMATS", "ExportResult", "NothingToShip", "Package", "export_shell",
           "formats_for", "package", "zip_bundle"]

ALL_FORMATS = (*FORMATS, "dat")
REQUEST_FORMATS = ("zip", *ALL_FORMATS)
"""What a client may ask for: the whole bundle (zip) or one format."""
MEDIA = {"knitout": "text/plain; charset=utf-8", "stitchmap": "image/png", "manifest": "application/json",
         "obj": "text/plain; charset=utf-8", "glb": "model/gltf-binary", "3dm": "application/octet-stream",
         "compas": "application/json", "speckle": "application/json",
         "dat": "application/octet-stream", "zip": "application/zip"}

Progress = Callable[[float, str], None]
"""``progress(fraction done, what is being done)``; it may raise to stop the export."""


class ExportResult:
    def __init__(self, files: dict[str, bytes], manifest: dict[str, Any]) -> None:
        self.files = files
        self.manifest = manifest

    @property
    def validation(self) -> dict[str, Any]:
        return self.manifest.get("validation", {"status": "not run"})


def formats_for(format: str, dat: bool = False) -> set[str]:
    """The formats computed for a request of ``format`` (the knitout and DAT verdicts travel in the
    manifest, so it comes along)."""
    if format == "zip":
        return set(FORMATS) | ({"dat"} if dat else set())
    return {format, "manifest"} if format in ("knitout", "dat") else {format}


def export_shell(design: Design, formats: set[str] | None = None, *, sections: set[str] | None = None,
                 validate: bool | None = None, max_validate_instructions: int = 2_000_000,
                 name: str = "shell", processes: int | None = None, progress: Progress | None = None) -> ExportResult:
    """Files and manifest; ``validate`` True runs every exported program on the interpreter, None
    runs it when the programs hold at most ``max_validate_instructions`` in all (the interpreter
    runs about 3,000 a second), False never. The outcome lands in the manifest. ``progress`` hears
    of each step (files, DAT conversion, the check program by program)."""
    formats = set(FORMATS) if formats is None else set(formats)
    want_dat = "dat" in formats
    core_formats = formats - {"dat"}
    report = progress or (lambda _f, _s: None)
    steps = _steps(design, core_formats, sections, want_dat)
    done = 0

    def step(label: str) -> None:
        nonlocal done
        done += 1
        report(min(0.95, 0.6 * done / steps), label)

    report(0.0, "started")
    files, manifest = (export_files(design, core_formats, sections=sections, name=name, on_step=step)
                       if core_formats else ({}, {}))
    if want_dat:
        manifest["dat"] = _dat(design, sections, name, files)
        step("converted to DAT")
        if "manifest.json" in files:
            files["manifest.json"] = json.dumps(manifest, indent=1).encode()
    programs = {k: v.decode() for k, v in files.items() if k.endswith(".k")}
    if programs:
        size = sum(s.get("knitout", {}).get("instructions", 0) for s in manifest.get("sections", []))
        if validate or (validate is None and size <= max_validate_instructions):
            def checked(n_done: int, total: int) -> None:
                report(0.6 + 0.39 * n_done / total, f"knitout check: {n_done} of {total} programs run "
                                                     "on the interpreter")

            manifest["validation"] = validate_programs(programs, design.machine.needle_count, processes=processes,
                                                       progress=checked)
        else:
            manifest["validation"] = {
                "status": "skipped",
                "reason": f"{size} knitout instructions exceed the check limit of {max_validate_instructions} "
                          "(the interpreter runs about 3,000 a second, a full-size section about a quarter of an "
                          "hour): ask for the check and it runs as queued work with its progress, section by "
                          "section (POST /api/v1/shells/{id}/exports with \"format\": \"knitout\", \"section\": "
                          "NAME, \"validate\": \"true\"), or here with `knitshell export --validate` or "
                          "`knitshell knitcheck FILE.k`"}
        if "manifest.json" in files:
            files["manifest.json"] = json.dumps(manifest, indent=1).encode()
    report(1.0, "done")
    return ExportResult(files, manifest)


def _steps(design: Design, formats: set[str], sections: set[str] | None, dat: bool) -> int:
    """How many ``on_step`` calls the export makes (the progress fraction's denominator)."""
    from core.knit.plan import section_names
    from core.shell.pattern import strut_pattern

    n = 1 if formats & NEEDS_FORM else 0
    if formats & {"knitout", "stitchmap", "manifest"}:
        names = section_names(strut_pattern(design), design)
        n += 1 + len([s for s in names if sections is None or s in sections])
    n += ("assembly" in formats) + bool(formats & GEOMETRY) + dat
    return max(n, 1)


class NothingToShip(ValueError):
    """The export produced no file of the asked format (a DAT the converter could not write): the
    reason is the manifest's report."""


@dataclass(frozen=True)
class Package:
    filename: str
    media_type: str
    content: bytes
    check: str
    """The knitout check's verdict: passed, failed, skipped or not run."""


def package(result: ExportResult, format: str, name: str) -> Package:
    """The one file a request of ``format`` downloads: the file itself, or a zip of several
    (the bundle, the assembly documents, every section's program)."""
    check = str(result.validation.get("status", "not run"))
    files = result.files
    if format in ("knitout", "dat"):
        files = {k: v for k, v in files.items() if k.endswith(".k" if format == "knitout" else ".dat")}
        if not files:
            raise NothingToShip(json.dumps(result.manifest.get("dat", {})))
    if format in ("zip", "assembly") or len(files) != 1:
        zipped = f"{name}" + ("" if format == "zip" else f"-{format}") + ".zip"
        return Package(zipped, MEDIA["zip"], zip_bundle(files), check)
    (fname, blob), = files.items()
    return Package(fname, MEDIA[format], blob, check)


DAT_OTHERWISE = ("where no DAT is written, export the section's knitout (--format knitout) and convert it with "
                 "CMU's knitout-backend-swg (knitout-to-dat.js, Node.js), which writes DAT for Shima Seiki's SWG "
                 "machines, or open the knitout in Shima Seiki's KnitPaint")
"""What a DAT export that could not write a section's DAT tells its user to do instead."""


def _dat(design: Design, sections: set[str] | None, name: str, files: dict[str, bytes]) -> dict[str, Any]:
    """Convert each section to DAT (knitout-to-dat-python, 540-needle bed) where it fits."""
    report: dict[str, Any] = {"converter": "knitout-to-dat-python 0.0.4 (its own environment)", "bed": DAT_BED,
                              "sections": {}, "otherwise": DAT_OTHERWISE}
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
