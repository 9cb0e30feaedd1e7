"""Small pictures of runs: a campaign's convergence curve. PNG bytes; the caller writes them."""

from __future__ import annotations

import io

import numpy as np

__all__ = ["convergence_png"]


def convergence_png(series: dict[str, list[float]], title: str = "", ylabel: str = "objective (with penalties)",
                    target: float | None = None, penalized: dict[str, list[bool]] | None = None,
                    flip: bool = False) -> bytes:
    """Each series' values per evaluation (dots) and its best so far (line). ``penalized`` marks, per series, the
    evaluations whose value carries a penalty (a broken constraint, a failed or invalid point): they are drawn
    as crosses along the top of the plot instead of stretching its scale. ``flip`` shows a maximized objective
    as itself (the search minimizes its negative)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    sign = -1.0 if flip else 1.0
    marks = {name: np.asarray((penalized or {}).get(name, [False] * len(v)), dtype=bool)
             for name, v in series.items()}
    ok = [x for name, vals in series.items() for x, m in zip(vals, marks[name], strict=True)
          if np.isfinite(x) and not m]
    top = sign * (max(ok) if not flip else min(ok)) if ok else 1.0
    for k, (name, values) in enumerate(series.items()):
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            continue
        x = np.arange(1, v.size + 1)
        colour = f"C{k}"
        bad = ~np.isfinite(v) | marks[name]
        ax.plot(x[~bad], sign * v[~bad], ".", color=colour, alpha=0.3, ms=4)
        if bad.any():
            ax.plot(x[bad], np.full(int(bad.sum()), top), "x", color=colour, alpha=0.5, ms=5,
                    label=f"{name}: penalized or failed ({int(bad.sum())})")
        best = np.minimum.accumulate(np.where(bad, np.inf, v))
        ax.step(x, sign * best, where="post", color=colour, lw=2, label=f"{name}: best so far")
    if target is not None:
        ax.axhline(target, color="0.3", ls="--", lw=1, label="target")
    if penalized is None and ok and max(ok) > 50 * max(1e-9, np.median(np.abs(ok))):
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
