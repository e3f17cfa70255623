"""Experiment 6 (Fig. 13): a push during a straight closed-loop run, and the recovery.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from echinus.control.routes import Route
from echinus.eval.experiments.common import Context, Section, _cm, trial_closed


def exp_disturbance(ctx: Context, p: dict[str, Any]) -> Section:
    n, length = int(p["trials"]), float(p["length"])
    path = Route.line(length)
    pushes: list[dict[str, Any]] = []
    for i in range(n):
        rng = np.random.default_rng([0x50555348, i])
        kind = "impulse" if i % 2 == 0 else "force"
        size = rng.uniform(*p["impulse"]) if kind == "impulse" else rng.uniform(*p["force"])
        pushes.append({"kind": kind, "time": float(rng.uniform(*p["push_after"])),
                       "direction": float(rng.uniform(0, 2 * math.pi)), "size": float(size),
                       "duration": float(rng.uniform(*p["force_duration"]))})
    res = ctx.run([(trial_closed, (path, p["plant"], i, float(p["timeout"])), {"push": pushes[i]})
                   for i in range(n)], "disturbance")
    rows, nums = [], []
    rec_n = 0
    for i, (r, push) in enumerate(zip(res, pushes, strict=True)):
        after = r.t > push["time"] + (push["duration"] if push["kind"] == "force" else 0.0)
        ct = path.cross_track(r.xy)
        dev = float(np.max(ct[after])) if np.any(after) else float("nan")
        # Back on the path: within the distance at some point after the worst deviation.
        k = int(np.argmax(np.where(after, ct, -1.0)))
        back = bool(np.any(ct[k:] < float(p["recover_distance"])))
        pushed = "push_position" in r.extra
        recovered = pushed and back and r.score["outcome"] == "reached"
        rec_n += recovered
        unit = "N s" if push["kind"] == "impulse" else f"N for {push['duration']:.1f} s"
        rows.append([i, f"{push['kind']} {push['size']:.1f} {unit}", f"{math.degrees(push['direction']):.0f}",
                     f"{push['time']:.1f}", _cm(dev), r.score["outcome"], "yes" if recovered else "no"])
        nums.append({"push": push, "pushed": pushed, "max_deviation_m": dev, "recovered": recovered, **r.score})
    rows.append(["all", "", "", "", "", "", f"{rec_n}/{n} recovered"])

    def draw(fig: Any) -> None:
        a = fig.subplots(1, 1)
        a.plot(path.points[:, 0], path.points[:, 1], "r-", lw=2, label="desired")
        for r, push, m in zip(res, pushes, nums, strict=True):
            a.plot(r.xy[:, 0], r.xy[:, 1], "-", color="b" if m["recovered"] else "m", lw=0.8, alpha=0.7)
            pp = r.extra.get("push_position")
            if pp:
                d = np.array([math.cos(push["direction"]), math.sin(push["direction"])]) * 0.15
                a.annotate("", xy=(pp[0] + d[0], pp[1] + d[1]), xytext=tuple(pp),
                           arrowprops={"arrowstyle": "->", "color": "k"})
        a.set_aspect("equal", adjustable="datalim")
        a.set_title(f"{n} pushed runs (arrows: push direction): {rec_n}/{n} recovered")
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
        a.grid(alpha=0.3)

    fig = ctx.figure("fig13_disturbance.png", draw, (10, 4.5))
    return Section(
        "disturbance",
        f"Closed loop along a {length} m line on the {p['plant']} plant; in each trial one push drawn from its seed: "
        f"alternately an impulse of {p['impulse'][0]}-{p['impulse'][1]} N s or a force of {p['force'][0]}-"
        f"{p['force'][1]} N for {p['force_duration'][0]}-{p['force_duration'][1]} s, in a uniform horizontal "
        f"direction, at t in {p['push_after']} s. Recovered = back within {p['recover_distance']} m of the path "
        "after the push and reaching the end.",
        ["trial", "push", "direction [deg]", "at [s]", "max deviation [cm]", "outcome", "recovered"], rows,
        "Fig. 13: 20 manual pushes off a straight run; the robot recovered the trajectory all 20 times.", [fig],
        numbers={"recovered": rec_n, "trials": n, "rate": rec_n / n, "runs": nums})
