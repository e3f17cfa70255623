"""How the baseline gaits compare with the proposed one (docs/baselines.md): side changes, heading
alternations, and the open-loop comparison table.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.routes import Route
from echinus.model.robot import RobotSpec
from echinus.planners import baseline_gait


def side_changes(offsets: Any, band: float = 0.015) -> int:
    """How many times a signed offset changes side, counting a side only once it is more than
    ``band`` [m] away from the path (hysteresis, so that noise about zero does not count)."""
    side = 0
    changes = 0
    for y in np.asarray(offsets, dtype=np.float64):
        s = 1 if y > band else (-1 if y < -band else 0)
        if s and side and s != side:
            changes += 1
        if s:
            side = s
    return changes


__all__ = ["side_changes"]


def chord_headings(path: Route, xy: Any, chord: float = 0.05) -> NDArray[np.float64]:
    """Headings [rad] of successive chords of ``chord`` [m] along a trajectory, relative to the path's
    direction at the chord's start (positive = to the left)."""
    q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = []
    a = q[0]
    for p in q[1:]:
        dv = p - a
        if float(np.linalg.norm(dv)) >= chord:
            s = path.closest(a)[0]
            t = path.tangent_at(s)
            out.append(math.atan2(t[0] * dv[1] - t[1] * dv[0], t[0] * dv[0] + t[1] * dv[1]))
            a = p
    return np.asarray(out)


def heading_alternations(path: Route, xy: Any, chord: float = 0.05, angle_deg: float = 30.0) -> int:
    """How often the trajectory's heading swings from one side of the path direction to the other,
    counting only chords more than ``angle_deg`` off the path direction (a zigzag's legs)."""
    hd = chord_headings(path, xy, chord)
    lim = math.radians(angle_deg)
    return side_changes(hd, lim)


# ----------------------------------------------------------------------------- the comparison table
def comparison_table(seeds: int = 5, paths: tuple[str, ...] = ("line", "s", "o"),
                     methods: tuple[str, ...] = ("discrete", "ik", "proposed")) -> list[dict[str, Any]]:
    """Each gait generated once (kinematically, or for "proposed" by ``generate_gait`` on the nominal
    plant) and deployed open loop on the nominal plant and on ``seeds`` prototype draws. Returns one
    row per (method, path, plant) with mean/std of the mean centroid cross-track error and completion."""
    from echinus.control.controller import ClosedLoopController
    from echinus.control.loop import generate_gait, replay_gait
    from echinus.eval.scoring import score_run
    from echinus.sim.plants import make_plant

    spec = RobotSpec.paper12()
    rows = []
    for name in paths:
        path = Route.preset(name)
        for m in methods:
            if m == "proposed":
                g, _ = generate_gait(make_plant("nominal", spec), ClosedLoopController(spec, path), timeout=400.0)
            else:
                g = baseline_gait(m, spec, path)
            for kind in ("nominal", "prototype"):
                sc = [score_run(replay_gait(make_plant(kind, spec, seed=sd), g), path, spec) for sd in range(seeds)]
                e = np.array([x.mean_cross_track for x in sc])
                comp = np.array([x.completion for x in sc])
                rows.append({"method": m, "path": name, "plant": kind, "seeds": seeds,
                             "error_mean_m": float(e.mean()), "error_std_m": float(e.std()),
                             "completion_mean": float(comp.mean()), "completion_std": float(comp.std()),
                             "gait_duration_s": g.duration})
    return rows


def _main() -> None:  # pragma: no cover - a research helper
    rows = comparison_table()
    print("| method | path | plant | centroid error mean +- std [m] | completion mean +- std | gait [s] |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['method']} | {r['path']} | {r['plant']} | {r['error_mean_m']:.3f} +- {r['error_std_m']:.3f} | "
              f"{r['completion_mean']:.2f} +- {r['completion_std']:.2f} | {r['gait_duration_s']:.0f} |")


if __name__ == "__main__":  # pragma: no cover
    _main()
