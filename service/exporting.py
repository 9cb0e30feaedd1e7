"""Export a shell (CLI and API): core's files, the independent knitout check, the zip bundle."""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

from core.design import Design
from core.export import export_files
from service.knitcheck import validate_programs

__all__ = ["ExportResult", "export_shell", "zip_bundle"]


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
    files, manifest = export_files(design, formats, sections=sections, name=name)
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


def zip_bundle(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
        for name in sorted(files):
            zf.writestr(name, files[name])
    return buf.getvalue()
