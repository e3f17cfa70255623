"""Why does the IK baseline roll or roll back? Written up in docs/baselines.md, "Statics": a per-tick trace
of a deployment (loaded feet, their support polygon, the centre against the plan) and the plan's static
margin against height and placement, with the nominal deployment's completion.

    python studies/ik_statics.py trace --height 0.24 --yaw 0 --speed 0.02   # the former plan
    python studies/ik_statics.py table                                      # height x yaw

Prints the trace or the table; the same lines go to ``--out`` (default ``docs/results/ik_statics/``) as
``trace.txt`` or ``table.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from echinus.control.loop import replay_gait
from echinus.control.routes import Route
from echinus.eval.scoring import score_run
from echinus.model.robot import RobotSpec
from echinus.planners.common import support_margin
from echinus.planners.ik import ik_plan
from echinus.sim.plants import make_plant
from echinus.util.files import write_text
from echinus.util.quat import quat_to_matrix

SPEC = RobotSpec.paper12()
RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "ik_statics"  # the default --out
LINES: list[str] = []  # what was printed, for the --out file


def say(line: str) -> None:
    print(line, flush=True)
    LINES.append(line)


def trace(path: Route, height: float, yaw: float | None, speed: float, every: float) -> None:
    plan = ik_plan(SPEC, path, height=height, start_yaw=yaw, speed=speed)
    g = plan.gait
    p = make_plant("nominal", SPEC)
    p.reset(**g.initial)
    steps = int(round(g.tick_period / p.dt))
    k_every = max(1, int(round(every / g.tick_period)))
    ps = g.meta["plan_summary"]
    say(f"start yaw {plan.params['start_yaw_deg']:g} deg, plan: {100 * ps['unsupported_fraction']:.1f} % "
          f"of rolling ticks unsupported, min margin {100 * ps['min_support_margin_m']:.2f} cm")
    for k in range(g.ticks):
        p.step(g.commands[k], steps)
        if k % k_every and k != g.ticks - 1:
            continue
        s = p.state
        w = SPEC.leg_directions @ quat_to_matrix(s.orientation).T
        feet = s.position[None] + w * (s.leg_lengths - SPEC.foot_radius)[:, None]
        f = np.linalg.norm(s.contact_forces, axis=1)
        loaded = np.flatnonzero(f > 0.2)
        pushing = [int(i) for i in loaded if g.commands[k, i] > 1e-6]
        say(f"t={s.time:6.2f} s phase {plan.phase[k]} centre x={s.position[0]:+.3f} y={s.position[1]:+.3f} "
              f"(plan x={plan.centre[k, 0]:+.3f}) loaded {loaded.tolist()} "
              f"[{', '.join(f'{f[i]:.1f}' for i in loaded)} N] "
              f"extending {pushing} plan stance {np.flatnonzero(plan.stance[k]).tolist()} "
              f"margin {100 * support_margin(feet[loaded, :2], s.position[:2]):+.1f} cm")


def table(path: Route, heights: list[float], yaws: list[float], speed: float) -> None:
    say("| height [m] | " + " | ".join(f"start yaw {y:g} deg" for y in yaws) + " |")
    say("|---|" + "---|" * len(yaws))
    for h in heights:
        cells = []
        for y in yaws:
            plan = ik_plan(SPEC, path, height=h, start_yaw=y, speed=speed)
            ps = plan.gait.meta["plan_summary"]
            sc = score_run(replay_gait(make_plant("nominal", SPEC), plan.gait), path, SPEC)
            cells.append(f"{100 * ps['unsupported_fraction']:.1f} % unsupported, min margin "
                         f"{100 * ps['min_support_margin_m']:+.2f} cm, completion {sc.completion:.2f}")
        say(f"| {h:g} | " + " | ".join(cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["trace", "table"])
    ap.add_argument("--path", default="line")
    ap.add_argument("--height", type=float, default=0.21)
    ap.add_argument("--yaw", type=float, default=None, help="start yaw [deg] (default: best_start_yaw)")
    ap.add_argument("--speed", type=float, default=0.015)
    ap.add_argument("--every", type=float, default=0.5, help="[s] between trace lines")
    ap.add_argument("--out", default=str(RESULTS), help="folder of trace.txt / table.md (default: %(default)s)")
    a = ap.parse_args()
    path = Route.preset(a.path)
    if a.what == "trace":
        trace(path, a.height, a.yaw, a.speed, a.every)
    else:
        table(path, [0.207, 0.21, 0.215, 0.22, 0.24], [0.0, 30.0], a.speed)
    write_text(Path(a.out) / ("trace.txt" if a.what == "trace" else "table.md"), "\n".join(LINES) + "\n")


if __name__ == "__main__":
    main()
