"""Small pictures of runs: a campaign's convergence curve. PNG bytes; the caller writes them."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["convergence_png"]


def convergence_png(series: dict[str, list[float]], title: str = "", ylabel: str = "objective (with penalties)",
                    target: float | None = None) -> bytes:
    """Each series' values per evaluation (dots) and its best so far (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for k, (name, values) in enumerate(series.items()):
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            continue
        x = np.arange(1, v.size + 1)
        colour = f"C{k}"
        ax.plot(x, v, ".", color=colour, alpha=0.3, ms=4)
        ax.step(x, np.minimum.accumulate(v), where="post", color=colour, lw=2, label=f"{name}: best so far")
    if target is not None:
        ax.axhline(target, color="0.3", ls="--", lw=1, label="target")
    finite = [x for vals in series.values() for x in vals if np.isfinite(x)]
    if finite and max(finite) > 50 * max(1e-9, np.median(np.abs(finite))):
        ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("evaluation")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper right")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()
