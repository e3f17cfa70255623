"""Experiment 2 (Fig. 9): obstacle avoidance, with obstacles known at the start and appearing mid-run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from echinus.control.routes import Route
from echinus.eval.experiments.common import CLEARANCE, Context, Section, _cm, trial_closed
from echinus.model.terrain import Terrain


def exp_obstacle(ctx: Context, p: dict[str, Any]) -> Section:
    path = Route.line(float(p["length"]))
    obstacle = {"center": list(p["center"]), "radius": float(p["radius"]), "appear_at": float(p["appear_at"])}
    # The obstacle is physical too: a square post the robot would bump into.
    post = Terrain.flat().with_box((*p["center"], 0.2), (float(p["radius"]), float(p["radius"]), 0.2))
    base, r = ctx.run([(trial_closed, (path, p["plant"], int(p["seed"]), float(p["timeout"])), {}),
                       (trial_closed, (path, p["plant"], int(p["seed"]), float(p["timeout"])),
                        {"obstacle": obstacle, "terrain": post})], "obstacle")
    c = np.asarray(p["center"], dtype=np.float64)
    d = np.linalg.norm(r.xy - c, axis=1) - float(p["radius"]) if len(r.xy) else np.array([np.nan])
    ct = path.cross_track(r.xy) if len(r.xy) else np.array([np.nan])
    past = r.xy[:, 0] > c[0] + float(p["radius"]) + 0.5
    rejoined = bool(np.any(ct[past] < 0.05)) if np.any(past) else False
    s = r.score
    nums = {"min_clearance_m": float(np.min(d)), "max_deviation_m": float(np.max(ct)), "rejoined": rejoined,
            **s, "without_obstacle": base.score}
    rows = [["with obstacle", s["outcome"], _cm(float(np.min(d))), _cm(float(np.max(ct))), "yes" if rejoined else "no",
             round(s["duration_s"], 1)],
            ["no obstacle", base.score["outcome"], "", _cm(base.score["max_cross_track_m"]), "", round(
                base.score["duration_s"], 1)]]

    def draw(fig: Any) -> None:
        from matplotlib.patches import Circle

        a = fig.subplots(1, 1)
        a.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2, label="desired")
        a.plot(base.xy[:, 0], base.xy[:, 1], ":", color="0.5", lw=1.2, label="no obstacle")
        a.plot(r.xy[:, 0], r.xy[:, 1], "b-", lw=1.5, label="with obstacle")
        a.add_patch(Circle(tuple(c), float(p["radius"]), color="k", alpha=0.6, label="obstacle"))
        a.add_patch(Circle(tuple(c), float(p["radius"]) + CLEARANCE, fill=False, ls="--", color="k",
                           label="detour circle"))
        k = int(np.searchsorted(r.t, float(p["appear_at"])))
        if k < len(r.xy):
            a.plot(*r.xy[k], "m*", ms=12, label=f"appears (t = {p['appear_at']} s)")
        a.set_aspect("equal", adjustable="datalim")
        a.legend(fontsize=8)
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
        a.grid(alpha=0.3)

    fig = ctx.figure("fig9_obstacle.png", draw, (10, 4.5))
    return Section(
        "obstacle",
        f"Closed loop on a {p['length']} m line on the {p['plant']} plant; an obstacle of radius {p['radius']} m at "
        f"{list(p['center'])} (a 0.4 m tall post in the terrain) appears to the tracker at t = {p['appear_at']} s; the "
        f"tracker replans the path along a circle {CLEARANCE:.2f} m wider than the obstacle (the robot's reach with "
        "its legs out plus half a lookahead). Clearance is "
        "from the robot's centre to the obstacle's surface. Rejoined = back within 5 cm of the path 0.5 m past it.",
        ["run", "outcome", "min clearance [cm]", "max deviation [cm]", "rejoined", "time [s]"], rows,
        "Qualitative (Fig. 9): the robot turns at an obtuse angle, then a right angle, follows the obstacle and "
        "continues along the path.", [fig], numbers=nums)
