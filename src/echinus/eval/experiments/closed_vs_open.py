"""Experiment 4 (Fig. 11): the closed loop against the open-loop replay of the same gait.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from echinus.eval.experiments.common import Context, Section, _cm, _mean_std, make_path, trial_closed, trial_replay


def gaits(p: dict[str, Any]) -> list[tuple[str, str]]:
    """The (method, path) gaits this experiment deploys."""
    return [("proposed", str(q)) for q in p["paths"]]


def exp_closed_vs_open(ctx: Context, p: dict[str, Any]) -> Section:
    paths, reps = list(p["paths"]), int(p["repeats"])
    ctx.gaits_for(gaits(p), "closed vs open: gaits")
    keys = [(q, s) for q in paths for s in range(reps)]
    closed = ctx.run([(trial_closed, (make_path(q), p["plant"], s), {}) for q, s in keys], "closed vs open: closed")
    opened = ctx.run([(trial_replay, (ctx.gaits[("proposed", q)], make_path(q), p["plant"], s), {}) for q, s in keys],
                     "closed vs open: open")
    rows: list[list[Any]] = []
    nums: dict[str, Any] = {}
    for q in paths:
        c = [r.score for k, r in zip(keys, closed, strict=True) if k[0] == q]
        o = [r.score for k, r in zip(keys, opened, strict=True) if k[0] == q]
        cm, cs = _mean_std([x["centroid_error_m"] for x in c])
        om, os_ = _mean_std([x["centroid_error_m"] for x in o])
        rows.append([q, _cm(cm), _cm(cs), f"{sum(x['outcome'] == 'reached' for x in c)}/{len(c)}", _cm(om), _cm(os_),
                     round(float(np.mean([x["completion"] for x in o])), 3)])
        nums[q] = {"closed_mean_m": cm, "closed_std_m": cs, "open_mean_m": om, "open_std_m": os_,
                   "closed": c, "open": o}

    def draw(fig: Any) -> None:
        a = fig.subplots(1, 1)
        x = np.arange(len(paths))
        a.bar(x - 0.2, [100 * nums[q]["closed_mean_m"] for q in paths], 0.4,
              yerr=[100 * nums[q]["closed_std_m"] for q in paths], capsize=3, label="closed loop")
        a.bar(x + 0.2, [100 * nums[q]["open_mean_m"] for q in paths], 0.4,
              yerr=[100 * nums[q]["open_std_m"] for q in paths], capsize=3, label="open loop (proposed gait)")
        a.set_xticks(x, paths)
        a.set_ylabel("mean centroid error [cm]")
        a.legend(fontsize=8)
        a.set_title(f"{reps} runs each on the {p['plant']} plant")

    fig = ctx.figure("fig11_closed_vs_open.png", draw, (7, 4.2))
    return Section(
        "closed_vs_open",
        f"Closed-loop tracking (IMU + camera, Fig. 7 right) vs open-loop deployment of the proposed gait "
        f"generated in the nominal model, on the {p['plant']} plant, seeds 0..{reps - 1}. Error = centroid error "
        "(as in experiment 3).",
        ["path", "closed mean [cm]", "closed std [cm]", "closed reached", "open mean [cm]", "open std [cm]",
         "open completion"], rows,
        "Fig. 11: on the straight line the open loop was slightly more accurate than the closed loop; on the "
        "other paths the closed loop was more accurate.", [fig], numbers=nums)
