"""Experiment 5 (Fig. 12): the closed loop straight across scattered boards (rough terrain).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.eval.experiments.common import SPEC, Context, Section, _cm, trial_closed
from echinus.eval.stats import format_rate
from echinus.model.terrain import Terrain
from echinus.util import validation as v


def tuned_gait() -> dict[str, Any]:
    """The packaged tuned law (``echinus/data/tuned.toml``: run 4 of docs/tuning.md) as a [gait] table."""
    text = resources.files("echinus").joinpath("data/tuned.toml").read_text(encoding="utf-8")
    return dict(tomllib.loads(text)["gait"])


# The laws compared on the same trials (issue 11): [gait] overrides on top of the run's law (the defaults,
# or `reproduce --gait FILE`). The first is the experiment's own; its trials make the table. "tuned" sets
# every parameter but the speed (the whole tuned table), so it is the same law whatever the run's law is.
LAWS: dict[str, dict[str, Any]] = {
    "default": {},
    "omni, no escape": {"escape_kicks": 0},
    "paper (Eq. 19 only)": {"law": "paper"},
    "tuned (echinus tune, run 4)": tuned_gait(),
}


def exp_rough(ctx: Context, p: dict[str, Any]) -> Section:
    n, length = int(p["trials"]), float(p["length"])
    path = Route.line(length)
    area = (0.3, length, -0.6, 0.6)
    count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))  # 24 boards per 6.4 m^2
    terrains = [Terrain.boards(seed=i, max_height=float(p["max_height"]), count=count, area=area) for i in range(n)]
    laws = [str(x) for x in p.get("laws", ["default"])]
    unknown = [x for x in laws if x not in LAWS]
    if unknown or not laws or laws[0] != "default":
        raise v.ConfigError(f"[rough] laws = {laws!r}: the first must be 'default', the others from {list(LAWS)}")
    jobs = [(trial_closed, (path, p["plant"], i, float(p["timeout"])),
             {"terrain": terrains[i], "stuck_time": float(p["stuck_time"]), "gait": LAWS[law] or None})
            for law in laws for i in range(n)]
    every = ctx.run(jobs, "rough")
    by_law = {law: every[k * n:(k + 1) * n] for k, law in enumerate(laws)}
    res = by_law["default"]
    ok = [r.score["outcome"] == "reached" for r in res]
    rate = sum(ok) / n
    rows = [[i, r.score["outcome"], round(r.score["completion"], 3), round(r.score["duration_s"], 1),
             _cm(r.score["mean_cross_track_m"])] for i, r in enumerate(res)]
    rows.append(["all", f"{sum(ok)}/{n} reached", f"success rate {100 * rate:.0f} %", "", ""])
    compared, run_law = {}, (ctx.gait or GaitParams()).to_dict()
    for law, rs in by_law.items():  # the same boards and plant draws, law by law
        k = sum(r.score["outcome"] == "reached" for r in rs)
        compared[law] = k
        rows.append([f"law: {law}", format_rate(k, n), "", "", ""])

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
        f"{p['stuck_time']} s (stuck) or at the {p['timeout']} s timeout. Failed trials count in the rate. "
        f"The last rows run the same trials with other laws: the default omni law without its escape "
        f"(escape_kicks = 0), the paper's law (Eq. 19 at the commanded heading, no remedy) and the law tuned "
        f"by echinus tune (echinus/data/tuned.toml: run 4 of docs/tuning.md, tuned on other boards).",
        ["trial", "outcome", "completion", "time [s]", "mean error [cm]"], rows,
        "Fig. 12: 20 trials on boards up to 50 % of the robot's size, success rate 70 %.", [fig],
        numbers={"success_rate": rate, "successes": sum(ok), "trials": [r.score for r in res], "boards": count,
                 "by_law": compared,  # each law's successes, and the parameters it ran with:
                 "law_params": {law: GaitParams.from_dict({**run_law, **LAWS[law]}).to_dict() for law in laws}})
