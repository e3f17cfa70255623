"""Experiment 3 (Fig. 10): open-loop comparison of the proposed gait with the manual discrete and the
inverse-kinematics gaits on the line, S and O paths.

"proposed" is the paper's gait picked over the prototype prior when the protocol has ``ensemble = N``
(echinus.eval.robust_gait: the law of a grid whose gait, generated on the nominal model, has the lowest
mean error on N prototypes of the tuning seeds); "one model" is the gait generated on the nominal model
alone with the default law (the proposed gait before issue 26).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from echinus.eval.experiments.common import (
    Context,
    Section,
    TrialResult,
    _cm,
    _mean_std,
    ensemble_method,
    make_path,
    trial_replay,
)


def gait_key(p: dict[str, Any], method: str) -> str:
    """The gait cache's name of a method of this table ("one model" is the nominal-model gait)."""
    if method == "one model":
        return "proposed"
    if method == "proposed" and int(p.get("ensemble", 0)) > 0:
        return ensemble_method(p["ensemble"], p.get("ensemble_alphas"), p.get("ensemble_betas"))
    return method


def gaits(p: dict[str, Any]) -> list[tuple[str, str]]:
    """The (method, path) gaits this experiment deploys."""
    return [(gait_key(p, str(m)), str(q)) for q in p["paths"] for m in p["methods"]]


def exp_open_loop(ctx: Context, p: dict[str, Any]) -> Section:
    paths, methods, reps = list(p["paths"]), list(p["methods"]), int(p["repeats"])
    ctx.gaits_for(gaits(p), "open loop: gaits")
    keys = [(q, m, s) for q in paths for m in methods for s in range(reps)]
    res = ctx.run([(trial_replay, (ctx.gaits[(gait_key(p, m), q)], make_path(q), p["plant"], s), {})
                   for q, m, s in keys],
                  "open loop: deploy")
    by: dict[tuple[str, str], list[TrialResult]] = {}
    for k, r in zip(keys, res, strict=True):
        by.setdefault(k[:2], []).append(r)
    rows, nums = [], {}
    for q in paths:
        for m in methods:
            rs = by[(q, m)]
            mean, std = _mean_std([r.score["centroid_error_m"] for r in rs])
            comp = float(np.mean([r.score["completion"] for r in rs]))
            reached = sum(r.score["outcome"] == "reached" for r in rs)
            rows.append([q, m, _cm(mean), _cm(std), round(comp, 3), f"{reached}/{len(rs)}"])
            nums[f"{q}/{m}"] = {"mean_error_m": mean, "std_error_m": std, "completion": comp, "reached": reached,
                                "trials": [r.score for r in rs]}
    best = {q: min(methods, key=lambda m: nums[f"{q}/{m}"]["mean_error_m"]) for q in paths}

    def draw(fig: Any) -> None:
        axs = fig.subplots(1, len(paths) + 1)
        w = 0.8 / len(methods)
        for j, m in enumerate(methods):
            means = [100 * nums[f"{q}/{m}"]["mean_error_m"] for q in paths]
            stds = [100 * nums[f"{q}/{m}"]["std_error_m"] for q in paths]
            axs[0].bar(np.arange(len(paths)) + j * w, means, w, yerr=stds, capsize=3, label=m)
        axs[0].set_xticks(np.arange(len(paths)) + w * (len(methods) - 1) / 2, paths)
        axs[0].set_ylabel("mean centroid error [cm]")
        axs[0].legend(fontsize=8)
        axs[0].set_title(f"{reps} deployments each")
        colors = {"proposed": "b", "one model": "c", "discrete": "g", "ik": "m"}
        for ax, q in zip(axs[1:], paths, strict=True):
            path = make_path(q)
            ax.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2)
            for m in methods:
                xy = by[(q, m)][0].xy
                ax.plot(xy[:, 0], xy[:, 1], ":", color=colors.get(m, "k"), lw=1.4, label=m)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(q)
            ax.grid(alpha=0.3)

    fig = ctx.figure("fig10_open_loop.png", draw, (4 * (len(paths) + 1), 4.2))
    nums["best"] = best
    picked = {q: ctx.gaits[(gait_key(p, "proposed"), q)].meta.get("ensemble") for q in paths}
    nums["ensemble"] = picked
    how = ("closed loop in the nominal model with the law picked over the prototype prior: each (alpha, beta) of "
           f"the grid generated nominal and deployed on {p.get('ensemble')} prototypes of the tuning seeds, lowest "
           "mean error wins (docs/gait.md; picked: " + ", ".join(
               f"{q} {e['alpha_deg']:g}/{e['beta_deg']:g} deg" for q, e in picked.items() if e) + "); one model: "
           "the default law generated nominal alone" if int(p.get("ensemble", 0)) > 0
           else "closed loop in the nominal model")
    return Section(
        "open_loop",
        f"Each method's gait generated once (proposed: {how}; discrete and IK: "
        f"kinematic planners, docs/baselines.md), then deployed open loop on the {p['plant']} plant with seeds "
        f"0..{reps - 1}. Error = centroid error: the mean of the centre's distance to the path and the path's distance "
        "to the centre's trajectory (so a run that stops short is not rewarded); mean and standard deviation over "
        "seeds.",
        ["path", "method", "mean error [cm]", "std [cm]", "completion", "reached"], rows,
        "Fig. 10: the proposed method has the smallest error and standard deviation on line, S and O; the "
        "discrete gait zigzags; the IK gait drifts from the line and covers only a quarter of the O.",
        [fig], notes="Lowest mean error per path: " + ", ".join(f"{q}: {m}" for q, m in best.items()) + ".",
        numbers=nums)
