"""How well a run followed its path (docs/experiments.md, scoring): cross-track error, the path's
distance to the trajectory, forward-only completion and the outcome.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.loop import Run
from echinus.control.routes import Route
from echinus.model.robot import RobotSpec


@dataclass(frozen=True)
class Score:
    """How well a run followed its path: cross-track errors [m], completion [-] and outcome."""

    mean_cross_track: float
    max_cross_track: float
    completion: float
    duration: float
    outcome: str
    path_error: float = 0.0  # [m] mean distance from the desired path to the nearest actual centre

    @property
    def centroid_error(self) -> float:
        """[m] The symmetric error the comparisons use: the mean of the trajectory-to-path and the
        path-to-trajectory distances, so that stopping short of the goal is not rewarded."""
        return 0.5 * (self.mean_cross_track + self.path_error)

    def to_dict(self) -> dict[str, Any]:
        return {"mean_cross_track_m": self.mean_cross_track, "max_cross_track_m": self.max_cross_track,
                "path_error_m": self.path_error, "centroid_error_m": self.centroid_error,
                "completion": self.completion, "duration_s": self.duration, "outcome": self.outcome}


def path_progress(path: Route, xy: NDArray[np.float64], window: float) -> NDArray[np.float64]:
    """Forward-only progress along ``path`` [m] of a sequence of points (as the tracker measures it).
    The readable reference of the compiled ``Route.progress``, which the scoring uses (equal bit for bit)."""
    s = 0.0
    out = np.empty(len(xy))
    for n, p in enumerate(xy):
        s = max(s, path.closest(p, s, s + window)[0])
        out[n] = s
    return out


def score_run(run: Run, path: Route, spec: RobotSpec, goal_tolerance: float = 0.05) -> Score:
    """Cross-track error of the centre to the desired path over the run (mean and max), the path's
    distance to the trajectory, completion = forward-only progress / path length, and the outcome (an
    open-loop run is ``reached`` when it ends within one robot radius of the end with all of the path
    covered)."""
    return score_track(run.position[:, :2], run.time, run.outcome, path, spec)


def score_track(xy: NDArray[np.float64], time: NDArray[np.float64], outcome: str, path: Route,
                spec: RobotSpec) -> Score:
    """``score_run`` from what it reads of a run: the centre's x, y [m] and time [s] per tick and the
    run's outcome (so that many runs can be scored in other processes without sending whole runs)."""
    ct = path.cross_track(xy) if len(xy) else np.zeros(1)
    stride = max(1, len(xy) // 1500)  # progress is forward-only: ~1500 samples resolve it to < 1 %
    prog = path.progress(xy[::stride], max(4 * spec.radius, 0.5)) if len(xy) else np.zeros(1)
    completion = float(min(1.0, prog[-1] / path.length))
    if outcome == "open-loop":
        end_ok = len(xy) and np.linalg.norm(xy[-1] - path.end) <= spec.radius
        outcome = "reached" if end_ok and completion >= 1.0 - spec.radius / path.length else "timeout"
    duration = float(time[-1]) if len(time) else 0.0
    return Score(float(np.mean(ct)), float(np.max(ct)), completion, duration, outcome, path_to_trajectory(path, xy))


def path_to_trajectory(path: Route, xy: NDArray[np.float64], spacing: float = 0.01) -> float:
    """Mean distance [m] from points every ``spacing`` along the desired path to the nearest point of
    the trajectory (large when part of the path was never covered)."""
    from scipy.spatial import cKDTree

    if len(xy) == 0:
        return float("nan")
    samples = path.point_at(np.linspace(0.0, path.length, max(2, int(path.length / spacing) + 1)))
    d, _ = cKDTree(xy).query(samples)
    return float(np.mean(d))
