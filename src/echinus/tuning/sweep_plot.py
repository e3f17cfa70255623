"""The figure of ``echinus sweep``: success rate and speed over one or two swept parameters."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def _cells(rows: list[dict[str, Any]], x: str, y: str | None) -> dict[tuple[Any, Any], list[dict[str, Any]]]:
    out: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
    for r in rows:
        if r["outcome"] == "invalid":
            continue
        out.setdefault((r[x], r[y] if y else None), []).append(r)
    return out


def _rate_speed(rs: list[dict[str, Any]]) -> tuple[float, float]:
    ok = [r for r in rs if r["outcome"] == "reached"]
    sp = [r["speed_m_s"] for r in ok if r["speed_m_s"] is not None and math.isfinite(r["speed_m_s"])]
    return len(ok) / len(rs), float(np.mean(sp)) if sp else math.nan


def plot_sweep(rows: list[dict[str, Any]], x: str, y: str | None, file: str, grid: bool = True) -> None:
    """Two panels: success rate [%] and mean speed of the reached trials [cm/s], each a map over
    (x, y) for a grid (cells = the grid's values; blank = no valid trial), a scatter for random draws,
    or a curve over x when there is no y. Rows are aggregated over seeds."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    cells = _cells(rows, x, y)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    n = len(rows)
    if not cells:
        for a in axes:
            a.text(0.5, 0.5, "no valid trial", ha="center", va="center")
    elif y is None:
        xs = sorted(cells, key=lambda c: (str(type(c[0])), c[0]))
        vals = [_rate_speed(cells[c]) for c in xs]
        labels = [str(c[0]) for c in xs]
        axes[0].bar(labels, [100 * r for r, _ in vals])
        axes[1].bar(labels, [100 * s for _, s in vals])
        for a in axes:
            a.set_xlabel(x)
    elif grid:
        xv = sorted({c[0] for c in cells}, key=lambda a: (str(type(a)), a))
        yv = sorted({c[1] for c in cells}, key=lambda a: (str(type(a)), a))
        for a, k, label in ((axes[0], 0, "success [%]"), (axes[1], 1, "speed of reached [cm/s]")):
            m = np.full((len(yv), len(xv)), np.nan)
            for (cx, cy), rs in cells.items():
                m[yv.index(cy), xv.index(cx)] = 100 * _rate_speed(rs)[k]
            im = a.imshow(m, origin="lower", aspect="auto", cmap="viridis", vmin=0 if k == 0 else None,
                          vmax=100 if k == 0 else None)
            for (i, j), val in np.ndenumerate(m):
                if np.isfinite(val):
                    a.text(j, i, f"{val:.0f}" if k == 0 else f"{val:.2f}", ha="center", va="center", fontsize=8,
                           color="k" if im.norm(val) > 0.6 else "w")
            a.set_xticks(range(len(xv)), [f"{t:g}" if isinstance(t, float) else str(t) for t in xv])
            a.set_yticks(range(len(yv)), [f"{t:g}" if isinstance(t, float) else str(t) for t in yv])
            a.set_xlabel(x)
            a.set_ylabel(y)
            fig.colorbar(im, ax=a, label=label)
    else:
        pts = [(c[0], c[1], *_rate_speed(rs)) for c, rs in cells.items()]
        for a, k, label in ((axes[0], 2, "success [%]"), (axes[1], 3, "speed of reached [cm/s]")):
            sc = a.scatter([p[0] for p in pts], [p[1] for p in pts], c=[100 * p[k] for p in pts], cmap="viridis")
            a.set_xlabel(x)
            a.set_ylabel(y)
            fig.colorbar(sc, ax=a, label=label)
    axes[0].set_title(f"success rate ({n} trials, over seeds)")
    axes[1].set_title("mean speed of the reached trials")
    fig.tight_layout()
    fig.savefig(file, dpi=110, format="png")
    plt.close(fig)
