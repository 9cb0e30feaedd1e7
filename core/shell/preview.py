"""Pictures of a shell: perspective and plan of the form (struts coloured by force, or by
utilization when the structure stage ran, with each load case's deflected form in the plan) and
the flat pattern with its pockets. Returns PNG bytes; the caller writes them. And a thumbnail: the form
in a small axonometric SVG (a catalog row's picture, Design Explorer's ``img``), drawn in a millisecond."""

from __future__ import annotations

import io

import numpy as np

from core.engine.solver import SolveResult
from core.shell.cable_net import CableNet
from core.shell.pattern import StrutPattern
from core.shell.structure import Structure
from core.types import FloatArray, IntArray

__all__ = ["preview_png", "thumbnail_svg"]


def preview_png(pattern: StrutPattern, net: CableNet, result: SolveResult, title: str = "",
                structure: Structure | None = None) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import cm, colors

    x = result.nodes
    s = pattern.n_struts
    struts = np.c_[np.arange(0, 2 * s, 2), np.arange(1, 2 * s, 2)]
    f = result.forces[:s]
    norm = colors.Normalize(vmin=float(f.min()), vmax=float(max(f.max(), f.min() + 1e-9)))
    cmap = matplotlib.colormaps["viridis_r"]
    label = "strut force (N)"
    if structure is not None:  # utilization, the worst load case: green 0 to red 1 and above
        f = structure.strut_utilization()
        norm = colors.Normalize(vmin=0.0, vmax=1.0)
        cmap = matplotlib.colormaps["RdYlGn_r"]
        label = "strut utilization (demand / capacity)"
    fig = plt.figure(figsize=(15, 5))
    ax = fig.add_subplot(1, 3, 1, projection="3d")
    for i, j in net.edges:
        ax.plot(*x[[i, j]].T, color="0.6", lw=0.5)
    for (i, j), fk in zip(struts, f, strict=True):
        ax.plot(*x[[i, j]].T, color=cmap(norm(fk)), lw=2.0)
    ax.scatter(x[pattern.feet, 0], x[pattern.feet, 1], x[pattern.feet, 2], color="red", s=12)  # type: ignore[misc]
    span = float(np.ptp(x, axis=0).max())
    c = x.mean(axis=0)
    ax.set_xlim(c[0] - span / 2, c[0] + span / 2)
    ax.set_ylim(c[1] - span / 2, c[1] + span / 2)
    ax.set_zlim(0, span)
    ax.set_title("form (struts by utilization)" if structure is not None else "form (struts by axial force)")
    ax2 = fig.add_subplot(1, 3, 2)
    for i, j in net.edges:
        ax2.plot(*x[[i, j], :2].T, color="0.7", lw=0.5)
    for (i, j), fk in zip(struts, f, strict=True):
        ax2.plot(*x[[i, j], :2].T, color=cmap(norm(fk)), lw=2.0)
    ax2.scatter(x[pattern.feet, 0], x[pattern.feet, 1], color="red", s=12, label="feet")
    if structure is not None:
        _load_cases(ax2, structure, struts)
    ax2.set_aspect("equal")
    ax2.set_title("plan (m)" + (", load cases deflected" if structure is not None else ""))
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax2, label=label)
    ax3 = fig.add_subplot(1, 3, 3)
    for o in pattern.outlines:
        ax3.fill(*np.r_[o, o[:1]].T, color="#f3e9d2", ec="0.4")
    xy = net.nodes
    for i, j in net.edges:
        ax3.plot(*xy[[i, j]].T, color="0.75", lw=0.4)
    for k, (i, j) in enumerate(struts):
        ax3.plot(*xy[[i, j]].T, color="#c2185b" if pattern.kind[k] == 0 else "#1565c0", lw=1.5)
    ax3.scatter(pattern.ends[:, 0], pattern.ends[:, 1], s=6, color="green", zorder=3, label="pockets")
    ax3.set_aspect("equal")
    ax3.set_title("flat pattern (course pink, wale blue)")
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def _load_cases(ax: object, structure: Structure, struts: np.ndarray) -> None:
    """Each load case's deflected struts in the plan, one colour each, with a legend."""
    for case, colour in zip(structure.cases, ("#6a1b9a", "#00838f", "#ef6c00", "#2e7d32"), strict=False):
        for k, (i, j) in enumerate(struts):
            ax.plot(*case.nodes[[i, j], :2].T, color=colour, lw=0.8, alpha=0.6,  # type: ignore[attr-defined]
                    label=case.name if k == 0 else None)
    ax.legend(fontsize=6, loc="upper right")  # type: ignore[attr-defined]


THUMBNAIL_VIEW = (np.radians(35.0), np.radians(22.0))
"""The thumbnail's view: azimuth and elevation (an axonometric, no perspective)."""
THUMBNAIL_CABLES = 1500
"""At most this many cable (or membrane) edges drawn, evenly thinned: a fine mesh is a grey haze at this size."""


def thumbnail_svg(nodes: FloatArray, struts: IntArray, cables: IntArray, feet: IntArray, width: int = 160,
                  height: int = 120, title: str = "") -> str:
    """The form as an axonometric SVG line drawing: cables grey, struts dark, feet red, the ground a line."""
    from html import escape

    az, el = THUMBNAIL_VIEW
    x = np.asarray(nodes, dtype=float)
    if x.size == 0:
        x = np.zeros((1, 3))
    u = np.cos(az) * x[:, 0] - np.sin(az) * x[:, 1]
    depth = np.sin(az) * x[:, 0] + np.cos(az) * x[:, 1]
    v = np.cos(el) * x[:, 2] - np.sin(el) * depth
    pad = 4.0
    span = max(float(np.ptp(u)), float(np.ptp(v)) * width / height, 1e-9)
    scale = (width - 2 * pad) / span
    cu, cv = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
    px = width / 2 + scale * (u - cu)
    py = height / 2 - scale * (v - cv)

    def path(edges: IntArray) -> str:
        return "".join(f"M{px[i]:.1f} {py[i]:.1f}L{px[j]:.1f} {py[j]:.1f}" for i, j in np.asarray(edges, dtype=int))

    cables = np.asarray(cables, dtype=int).reshape(-1, 2)
    if len(cables) > THUMBNAIL_CABLES:
        cables = cables[np.linspace(0, len(cables) - 1, THUMBNAIL_CABLES).astype(int)]
    dots = "".join(f'<circle cx="{px[k]:.1f}" cy="{py[k]:.1f}" r="1.8"/>' for k in np.asarray(feet, dtype=int))
    label = f"<title>{escape(title)}</title>" if title else ""
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" role="img">{label}'
            f'<path d="{path(cables)}" stroke="#9e9e9e" stroke-width="0.5" fill="none"/>'
            f'<path d="{path(struts)}" stroke="#263238" stroke-width="1.4" fill="none" stroke-linecap="round"/>'
            f'<g fill="#d32f2f">{dots}</g></svg>')
