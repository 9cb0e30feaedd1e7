"""The benchmark page: each benchmark command rewrites its own section of ``docs/benchmarks.md``
(between ``<!-- BEGIN name -->`` and ``<!-- END name -->``), so the tables there are the last
run's output, never typed by hand."""

from __future__ import annotations

import datetime
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"

__all__ = ["PAGE", "publish", "table"]


def table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A markdown table; floats keep the text the caller formatted."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def publish(name: str, command: str, body: str) -> None:
    """Replace section ``name`` of the page with ``body``, stamped with the command, date and machine."""
    stamp = (f"`{command}` on {datetime.date.today().isoformat()}, {platform.machine()} with "
             f"{os.cpu_count()} cores, Python {platform.python_version()}:")
    section = f"<!-- BEGIN {name} -->\n{stamp}\n\n{body.strip()}\n<!-- END {name} -->"
    text = PAGE.read_text() if PAGE.exists() else "# Benchmarks\n"
    begin, end = f"<!-- BEGIN {name} -->", f"<!-- END {name} -->"
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + section + rest.split(end, 1)[1]
    else:
        text = text.rstrip() + "\n\n" + section + "\n"
    PAGE.write_text(text)
    print(f"updated {PAGE.relative_to(ROOT)} ({name})")
