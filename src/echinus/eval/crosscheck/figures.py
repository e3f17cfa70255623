"""The cross-check's figures (PNG, written atomically).
"""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from echinus.eval.crosscheck.metrics import STANCE_FORCE, TICK, Config, G
from echinus.util.files import write_with


# ------------------------------------------------------------------------------------ figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: FsPath) -> None:
    write_with(path, lambda f: fig.savefig(f, dpi=110, format="png"))
    _plt().close(fig)


COLORS = {"echinus": "tab:blue", "echinus_dt2": "tab:cyan", "mujoco": "tab:red", "mujoco_stiff": "tab:orange"}


LABELS = {"echinus": "echinus (dt)", "echinus_dt2": "echinus (dt/2)", "mujoco": "MuJoCo (dt)",
          "mujoco_stiff": "MuJoCo, kv = 1e4"}


def fig_progress(a: dict[str, Any], cfg: Config, path: FsPath) -> None:
    plt = _plt()
    hs = list(cfg.headings_deg)
    ncol = min(4, len(hs))
    nrow = int(math.ceil(len(hs) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False, sharex=True)
    runs = {(r["attitude"], r["heading_deg"]): r for r in a["runs"]}
    for ax, hd in zip(axes.ravel(), hs, strict=False):
        e = np.array([math.cos(math.radians(hd)), math.sin(math.radians(hd))])
        for key in ("echinus", "echinus_dt2", "mujoco"):
            tr = a["_traces"][key][hd]
            prog = (tr["position"][:, :2] - tr["position"][0, :2]) @ e
            ax.plot(tr["time"], prog, color=COLORS[key], lw=1.0 if key != "echinus_dt2" else 0.8,
                    ls="-" if key != "echinus_dt2" else "--", label=LABELS[key])
            tips = runs[(cfg.attitudes[0], hd)][key]["tip_times_s"]
            if key != "echinus_dt2" and tips:
                ax.plot(tips, np.interp(tips, tr["time"], prog), "|", color=COLORS[key], ms=8)
        ax.set_title(f"heading {hd:g} deg", fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("distance along heading [m]")
    for ax in axes.ravel()[len(hs):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Gait law at a fixed heading from the resting pose ({cfg.attitudes[0]}); ticks = tips", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def fig_metrics(a: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    panels = [("rate_m_per_s", "rolled distance / s [cm/s]", 100.0), ("drift_deg", "heading drift [deg]", 1.0),
              ("period_mean_s", "cycle period (mean tip interval) [s]", 1.0),
              ("force_per_stance_leg_N", "mean force / stance leg [N]", 1.0),
              ("force_peak_N", "peak normal force [N] (100 Hz)", 1.0), ("first_tip_s", "first tip [s]", 1.0)]
    fig, axes = plt.subplots(2, 3, figsize=(11, 6.6))
    marks = {"face": "o", "tilt-x10": "^", "tilt-y10": "s"}
    for ax, (m, lab, k) in zip(axes.ravel(), panels, strict=True):
        x = np.array([r["echinus"][m] for r in a["runs"]]) * k
        for other, col in (("echinus_dt2", "tab:cyan"), ("mujoco", "tab:red")):
            y = np.array([r[other][m] for r in a["runs"]]) * k
            for att, mk in marks.items():
                sel = np.array([r["attitude"] == att for r in a["runs"]])
                if sel.any():
                    ax.scatter(x[sel], y[sel], s=18, marker=mk, color=col, alpha=0.75,
                               label=f"{LABELS[other]}, {att}" if m == "rate_m_per_s" else None)
        both = np.concatenate([x] + [np.array([r[o][m] for r in a["runs"]]) * k for o in ("echinus_dt2", "mujoco")])
        if np.isfinite(both).any():
            lo, hi = np.nanmin(both), np.nanmax(both)
            pad = 0.1 * (hi - lo + 1e-9)
            ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k-", lw=0.6)
        ax.set_xlabel(f"echinus (dt): {lab}", fontsize=8)
        ax.set_ylabel("other", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=6, loc="upper left")
    fig.suptitle("Per-run metrics against echinus (dt): MuJoCo (red) and echinus at dt/2 (cyan)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def fig_forces(a: dict[str, Any], cfg: Config, path: FsPath) -> None:
    plt = _plt()
    fig, (h, t) = plt.subplots(1, 2, figsize=(11, 3.8))
    bins = np.linspace(0, 60, 61)
    for key in ("echinus", "mujoco"):
        fn = np.concatenate([tr["fn"][1:].ravel() for tr in a["_traces"][key].values()])
        h.hist(fn[fn > STANCE_FORCE], bins=bins, histtype="step", density=True, color=COLORS[key], label=LABELS[key])
    h.axvline(cfg.spec.mass * G / 3, color="k", lw=0.6, ls=":", label="m g / 3")
    h.set_xlabel("stance-foot normal force [N] (100 Hz samples)")
    h.set_ylabel("density")
    h.set_yscale("log")
    h.legend(fontsize=8)
    hd = cfg.headings_deg[min(len(cfg.headings_deg) - 1, 4)]
    for key in ("echinus", "mujoco"):
        tr = a["_traces"][key][hd]
        tt = np.arange(len(tr["fn"])) * TICK
        sel = tt <= min(12.0, tt[-1])
        t.plot(tt[sel], tr["fn"][sel].max(axis=1), color=COLORS[key], lw=0.8, label=f"{LABELS[key]}: max over feet")
        t.plot(tt[sel], tr["fn"][sel].sum(axis=1), color=COLORS[key], lw=0.5, alpha=0.5, ls="--",
               label=f"{LABELS[key]}: sum")
    t.set_xlabel("time [s]")
    t.set_ylabel("normal force [N]")
    t.set_title(f"heading {hd:g} deg, first 12 s", fontsize=9)
    t.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def fig_replay(b: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    fig, (a, s) = plt.subplots(1, 2, figsize=(11, 4.2))
    pts = np.asarray(b["_path"])
    a.plot(pts[:, 0], pts[:, 1], "k-", lw=2, alpha=0.3, label="desired line")
    for key, tr in b["_traces"].items():
        col = COLORS.get(key, "0.6")
        lw = 1.4 if key in COLORS else 0.7
        a.plot(tr["xy"][:, 0], tr["xy"][:, 1], color=col, lw=lw, label=LABELS.get(key, key))
        if key != "echinus":
            s.plot(tr["time"], tr["sep"] * 100, color=col, lw=lw, label=LABELS.get(key, key))
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.set_title("open-loop replay of one gait file", fontsize=9)
    a.legend(fontsize=7)
    s.set_xlabel("time [s]")
    s.set_ylabel("distance from the echinus replay [cm]")
    s.grid(alpha=0.3)
    s.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def fig_sweep(c: dict[str, Any], path: FsPath) -> None:
    plt = _plt()
    rows = c["variants"]
    names = [r["name"] for r in rows]
    y = np.arange(len(rows))
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 0.35 * len(rows) + 1.8), sharey=True)
    a.barh(y, [r["score"] for r in rows], color=["tab:green" if r["name"] == c["best"] else "tab:gray" for r in rows])
    a.set_yticks(y, names, fontsize=8)
    a.invert_yaxis()
    a.set_xlabel("disagreement score (smaller = closer)")
    w = 0.2
    for k, (m, lab) in enumerate((("rate_m_per_s", "rolled rate"), ("period_mean_s", "cycle period"),
                                  ("first_tip_s", "first tip"), ("force_per_stance_leg_N", "force / stance leg"))):
        val = [r["compare"][m]["other_mean"] / r["compare"][m]["ref_mean"] if r["compare"][m]["n"] else np.nan
               for r in rows]
        b.barh(y + (k - 1.5) * w, np.asarray(val) - 1.0, height=w, label=lab)
    b.axvline(0, color="k", lw=0.6)
    b.set_xlabel("MuJoCo mean / echinus mean - 1")
    b.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)
