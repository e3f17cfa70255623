"""Experiment 1 (Fig. 8): omnidirectional motion and the L-shaped path, open-loop gaits generated in the
model and replayed on the prototype plant.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from echinus.control.routes import Route
from echinus.eval.experiments.common import Context, Section, _cm, trial_generate, trial_replay


def exp_omni(ctx: Context, p: dict[str, Any]) -> Section:
    n = int(p["headings"])
    heads = [2 * math.pi * k / n for k in range(n)]
    paths = [Route.line(float(p["length"]), h) for h in heads]
    lpath = Route.l_shape(float(p["l_first"]), float(p["l_second"]))
    gens = ctx.run([(trial_generate, (q,), {}) for q in [*paths, lpath]], "omni: gaits")
    res = ctx.run([(trial_replay, (g, q, p["plant"], int(p["seed"])), {}) for g, q in
                   zip(gens, [*paths, lpath], strict=True)], "omni: deploy")
    rows, nums = [], []
    for h, r in zip(heads, res[:n], strict=True):
        s = r.score
        end_err = float(np.linalg.norm(r.xy[-1] - paths[heads.index(h)].end)) if len(r.xy) else float("nan")
        rows.append([f"{math.degrees(h):.0f}", _cm(s["mean_cross_track_m"]), _cm(s["max_cross_track_m"]),
                     round(s["completion"], 3), _cm(end_err)])
        nums.append({"heading_deg": math.degrees(h), **s, "end_error_m": end_err})
    ls = res[n].score
    rows.append(["L path", _cm(ls["mean_cross_track_m"]), _cm(ls["max_cross_track_m"]), round(ls["completion"], 3),
                 _cm(float(np.linalg.norm(res[n].xy[-1] - lpath.end)))])

    def draw(fig: Any) -> None:
        a, b = fig.subplots(1, 2)
        for q, r in zip(paths, res[:n], strict=True):
            a.plot(q.points[:, 0], q.points[:, 1], "r-", lw=2)
            a.plot(r.xy[:, 0], r.xy[:, 1], "b:", lw=1.5)
        a.set_title(f"{n} headings, {p['length']} m each (red: desired, blue: actual)")
        b.plot(lpath.points[:, 0], lpath.points[:, 1], "r-", lw=2, label="desired")
        b.plot(res[n].xy[:, 0], res[n].xy[:, 1], "b:", lw=1.5, label="actual")
        b.set_title("L-shaped path")
        b.legend(fontsize=8)
        for ax in (a, b):
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.grid(alpha=0.3)

    fig = ctx.figure("fig8_omni.png", draw, (11, 5))
    return Section(
        "omni",
        f"Gaits generated in the nominal model for {n} straight runs of {p['length']} m at uniform headings from "
        f"the same start and for an L path ({p['l_first']} m + {p['l_second']} m), each deployed open loop on the "
        f"{p['plant']} plant (seed {p['seed']}).",
        ["heading [deg]", "mean error [cm]", "max error [cm]", "completion", "end error [cm]"], rows,
        "Qualitative (Fig. 8): every direction is reached; the initial error is large in some directions and "
        "then recovers; the L path's error grows in its second half (long open-loop deployment, dead points).",
        [fig], numbers={"headings": nums, "l_path": ls})
