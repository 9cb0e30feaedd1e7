"""Pictures of a shell: perspective and plan of the form (struts coloured by force) and the flat
pattern with its pockets. Returns PNG bytes; the caller writes them."""

from __future__ import annotations

import io

import numpy as np

from core.engine.solver import SolveResult
from core.shell.cable_net import CableNet
from core.shell.pattern import StrutPattern

__all__ = ["preview_png"]


def preview_png(pattern: StrutPattern, net: CableNet, result: SolveResult, title: str = "") -> bytes:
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
    ax.set_title("form (struts by axial force)")
    ax2 = fig.add_subplot(1, 3, 2)
    for i, j in net.edges:
        ax2.plot(*x[[i, j], :2].T, color="0.7", lw=0.5)
    for (i, j), fk in zip(struts, f, strict=True):
        ax2.plot(*x[[i, j], :2].T, color=cmap(norm(fk)), lw=2.0)
    ax2.scatter(x[pattern.feet, 0], x[pattern.feet, 1], color="red", s=12, label="feet")
    ax2.set_aspect("equal")
    ax2.set_title("plan (m)")
    fig.colorbar(cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax2, label="strut force (N)")
    ax3 = fig.add_subplot(1, 3, 3)
    for o in pattern.outlines:
        ax3.fill(*np.r_[o, o[:1]].T, color="#f3e9d2", ec="0.4")
    xy = pattern.ends
    for i, j in net.edges:
        ax3.plot(*xy[[i, j]].T, color="0.75", lw=0.4)
    for k, (i, j) in enumerate(struts):
        ax3.plot(*xy[[i, j]].T, color="#c2185b" if pattern.kind[k] == 0 else "#1565c0", lw=1.5)
    ax3.scatter(xy[:, 0], xy[:, 1], s=6, color="green", zorder=3, label="pockets")
    ax3.set_aspect("equal")
    ax3.set_title("flat pattern (course pink, wale blue)")
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()
