"""Experiment 5 (Fig. 12): the closed loop straight across scattered boards (rough terrain).
"""

from __future__ import annotations

from typing import Any

from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, Context, Section, _cm, trial_closed
from echinus.model.terrain import Terrain


def exp_rough(ctx: Context, p: dict[str, Any]) -> Section:
    n, length = int(p["trials"]), float(p["length"])
    path = Route.line(length)
    area = (0.3, length, -0.6, 0.6)
    count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))  # 24 boards per 6.4 m^2
    terrains = [Terrain.boards(seed=i, max_height=float(p["max_height"]), count=count, area=area) for i in range(n)]
    res = ctx.run([(trial_closed, (path, p["plant"], i, float(p["timeout"])),
                    {"terrain": terrains[i], "stuck_time": float(p["stuck_time"])}) for i in range(n)], "rough")
    ok = [r.score["outcome"] == "reached" for r in res]
    rate = sum(ok) / n
    rows = [[i, r.score["outcome"], round(r.score["completion"], 3), round(r.score["duration_s"], 1),
             _cm(r.score["mean_cross_track_m"])] for i, r in enumerate(res)]
    rows.append(["all", f"{sum(ok)}/{n} reached", f"success rate {100 * rate:.0f} %", "", ""])

    def draw(fig: Any) -> None:
        from echinus.eval.plots import draw_terrain_xy

        a = fig.subplots(1, 1)
        draw_terrain_xy(a, terrains[0])
        a.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2, label="desired")
        for r, good in zip(res, ok, strict=True):
            a.plot(r.xy[:, 0], r.xy[:, 1], "-" if good else "--", color="b" if good else "m", lw=0.9, alpha=0.7)
        a.set_aspect("equal", adjustable="datalim")
        a.set_title(f"{n} trials (boards of trial 0 shown; blue reached, magenta failed): {100 * rate:.0f} %")
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")

    fig = ctx.figure("fig12_rough.png", draw, (10, 4.5))
    return Section(
        "rough",
        f"Closed loop along a {length} m line across {count} seeded boards (trial i uses boards seed i) piled up to "
        f"{p['max_height']} m (50 % of the robot's {2 * SPEC.leg_length_min:.2f} m size) on the {p['plant']} plant. "
        f"Success = reaching the end; a trial fails when its progress along the path gains less than 5 cm in "
        f"{p['stuck_time']} s (stuck) or at the {p['timeout']} s timeout. Failed trials count in the rate.",
        ["trial", "outcome", "completion", "time [s]", "mean error [cm]"], rows,
        "Fig. 12: 20 trials on boards up to 50 % of the robot's size, success rate 70 %.", [fig],
        numbers={"success_rate": rate, "successes": sum(ok), "trials": [r.score for r in res], "boards": count})
