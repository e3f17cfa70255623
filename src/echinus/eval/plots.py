"""Figures (matplotlib, Agg): written through echinus.util.files.write_with so they appear whole or not at all."""

from __future__ import annotations

from typing import Any

import numpy as np

from echinus.model.terrain import Box, Terrain


def _figure(*args: Any, **kw: Any) -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kw)


def draw_terrain_xy(ax: Any, terrain: Terrain) -> None:
    """Boxes as shaded footprints, darker when taller."""
    from matplotlib.patches import Polygon

    boxes = [p for p in terrain.primitives if isinstance(p, Box)]
    top = max((float(b.center[2] + b.half_extents[2]) for b in boxes), default=1.0)
    for b in boxes:
        R = b.rotation()
        hx, hy = b.half_extents[0], b.half_extents[1]
        corners = np.array([[-hx, -hy, 0], [hx, -hy, 0], [hx, hy, 0], [-hx, hy, 0]]) @ R.T + b.center
        shade = 0.25 + 0.6 * float(b.center[2] + b.half_extents[2]) / top
        ax.add_patch(Polygon(corners[:, :2], closed=True, color=(0.55, 0.4, 0.25, shade), lw=0))


def plot_drop(rec: dict[str, np.ndarray], terrain: Terrain, path: str) -> None:
    fig, (a, b) = _figure(1, 2, figsize=(10, 4.2))
    draw_terrain_xy(a, terrain)
    p = rec["position"]
    a.plot(p[:, 0], p[:, 1], "b-", lw=1.5, label="centre")
    a.plot(p[0, 0], p[0, 1], "go", label="start")
    a.plot(p[-1, 0], p[-1, 1], "rs", label="end")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_title("centre of mass, top view")
    a.legend(loc="best", fontsize=8)
    t = rec["time"]
    b.plot(t, p[:, 2], "b-", label="height z [m]")
    b.set_xlabel("time [s]")
    b.set_ylabel("z [m]")
    b2 = b.twinx()
    b2.plot(t, np.linalg.norm(rec["velocity"], axis=1), "r-", lw=0.8, label="speed [m/s]")
    b2.set_ylabel("speed [m/s]", color="r")
    b.set_title("height and speed")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)


def plot_run(run: Any, path: Any, terrain: Terrain, title: str, file: str) -> None:
    """Desired vs actual path (like the paper's Fig. 8) and the cross-track error over time."""
    fig, (a, b) = _figure(1, 2, figsize=(11, 4.8), gridspec_kw={"width_ratios": [1.3, 1]})
    draw_terrain_xy(a, terrain)
    cam = run.camera[~np.isnan(run.camera[:, 0])] if len(run.camera) else np.zeros((0, 2))
    if len(cam):
        a.plot(cam[:, 0], cam[:, 1], ".", color="0.75", ms=1.0, alpha=0.5, label="camera", zorder=1)
    a.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2, label="desired", zorder=2)
    p = run.position
    if len(p):
        a.plot(p[:, 0], p[:, 1], "b:", lw=1.8, label="actual (centre)", zorder=3)
        a.plot(p[0, 0], p[0, 1], "go", ms=6, label="start", zorder=4)
        a.plot(p[-1, 0], p[-1, 1], "bs", ms=6, label="end", zorder=4)
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(loc="best", fontsize=8)
    a.grid(alpha=0.3)
    if len(p):
        ct = path.cross_track(p[:, :2])
        b.plot(run.time, 100 * ct, "b-", lw=1)
        b.axhline(100 * float(np.mean(ct)), color="k", ls="--", lw=0.8, label=f"mean {100 * np.mean(ct):.1f} cm")
        b.legend(loc="best", fontsize=8)
    b.set_xlabel("time [s]")
    b.set_ylabel("cross-track error [cm]")
    b.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(file, dpi=110, format="png")
    import matplotlib.pyplot as plt

    plt.close(fig)


def plot_search(path: Any, hist: list[dict[str, Any]], fin: dict[str, Any], stage_key: str | None = None) -> None:
    """The learning curve of a CMA-ES search (``echinus tune``'s objective.png, ``echinus train``'s
    learning_curve.png): every candidate's objective per generation, the best and the mean, the start and
    the chosen result on validation seeds; with ``stage_key``, a dotted line where that entry of the
    history changes (a new curriculum stage)."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from echinus.util import files

    fig, ax = _figure(figsize=(7, 4))
    g = [h["generation"] for h in hist]
    for h in hist:
        ax.plot([h["generation"]] * len(h["objectives"]), h["objectives"], ".", color="0.7", ms=3)
    ax.plot(g, [h["objective_best"] for h in hist], "b-o", ms=3, label="best of the generation")
    ax.plot(g, [h["objective_mean"] for h in hist], "g-", label="mean of the generation")
    if hist and "law_objective" in hist[0]:
        ax.plot(g, [h["law_objective"] for h in hist], "k-", lw=0.8, label="the law on the same trials")
    if stage_key is not None:
        for i, h in enumerate(hist):
            if i and h[stage_key] != hist[i - 1][stage_key]:
                ax.axvline(h["generation"] - 0.5, color="0.5", ls=":", lw=0.8)
    start = fin["candidates"][0]["objective"]
    ax.axhline(start, color="k", ls=":", label=f"start on validation ({start:.3f})")
    ax.axhline(fin["objective"], color="r", ls="--", label=f"chosen on validation ({fin['objective']:.3f})")
    ax.set_xlabel("generation" + (" (dotted: a new curriculum stage)" if stage_key else ""))
    ax.set_ylabel("objective (mean over tuning trials)")
    ax.set_title("per trial: reached = 1 + speed bonus, else completion", fontsize=9)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(fontsize=8)
    fig.tight_layout()
    files.write_with(path, lambda p: fig.savefig(p, dpi=110, format="png"))
    plt.close(fig)
