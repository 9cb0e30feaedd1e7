"""A section's stitch map as an indexed-colour PNG, one pixel per stitch, with a legend.

The open equivalent of the KnitPaint compressed pattern (paper Sec. 3.2; its format is not
public): the map occupies pixels x = 0..needles-1, y = 0..courses-1 with course 0 (knitted
first) at the bottom row, as KnitPaint draws it; the palette indices are the stitch codes of
``core.knit.plan`` (``LEGEND`` and the section's knit zones); a legend panel sits to the right of the map,
separated by a blank column band. The PNG also carries the legend and the map size as text chunks.
"""

from __future__ import annotations

import io

import numpy as np

from core.knit.plan import PALETTE, Section

__all__ = ["LEGEND_WIDTH", "stitchmap_png"]

LEGEND_WIDTH = 340
_TEXT = 5  # palette index of the legend's text


def _wrap(text: str, width: float, draw: object) -> list[str]:
    """``text`` in lines no wider than ``width`` pixels (words kept whole)."""
    lines: list[str] = []
    for word in text.split():
        trial = f"{lines[-1]} {word}" if lines else word
        if lines and draw.textlength(trial) <= width:  # type: ignore[attr-defined]
            lines[-1] = trial
        else:
            lines.append(word)
    return lines or [""]


def stitchmap_png(section: Section) -> bytes:
    from PIL import Image, ImageDraw, PngImagePlugin

    h, w = section.map.shape
    measure = ImageDraw.Draw(Image.new("P", (1, 1)))
    legend = section.legend
    labels = {code: _wrap(label, LEGEND_WIDTH - 46, measure) for code, label in legend.items()}
    rows = [max(24, 12 * len(lines) + 10) for lines in labels.values()]
    panel_h = max(h, sum(rows) + 40)
    canvas = np.zeros((panel_h, w + LEGEND_WIDTH), dtype=np.uint8)
    canvas[:, w:] = 0
    canvas[panel_h - h:, :w] = section.map[::-1]
    img = Image.fromarray(canvas, mode="P")
    palette = [0] * 768
    for code, rgb in PALETTE.items():
        palette[3 * code:3 * code + 3] = list(rgb)
    palette[3 * _TEXT:3 * _TEXT + 3] = [0, 0, 0]
    img.putpalette(palette)
    draw = ImageDraw.Draw(img)
    x0 = w + 16
    draw.text((x0, 8), f"{section.name}: {w} needles x {h} courses", fill=_TEXT)
    y = 32
    for (code, lines), row in zip(labels.items(), rows, strict=True):
        draw.rectangle([x0, y, x0 + 14, y + 14], fill=code, outline=_TEXT)
        for k, line in enumerate(lines):  # each label whole, wrapped to the panel
            draw.text((x0 + 22, y + 2 + 12 * k), line, fill=_TEXT)
        y += row
    info = PngImagePlugin.PngInfo()
    info.add_text("knitshell:map", f"x 0..{w - 1}, y {panel_h - h}..{panel_h - 1}; course 0 at the bottom")
    for code, label in legend.items():
        info.add_text(f"knitshell:index-{code}", label)
    buf = io.BytesIO()
    img.save(buf, format="PNG", optimize=True, pnginfo=info)
    return buf.getvalue()
