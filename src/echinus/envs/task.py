"""The task shared by the Gymnasium environments: follow a straight route; batched numpy, no Gymnasium.

Observation (9 float32, per robot):

| index | what | unit |
|---|---|---|
| 0-3 | IMU attitude quaternion (w, x, y, z), body -> world, with the IMU's noise | - |
| 4-5 | camera position of the centre, in the route frame (along, left of the route) | m |
| 6-7 | cos, sin of the desired heading psi_d (world frame) | - |
| 8 | heading error psi_d - route heading, wrapped to (-pi, pi] (the tracker's correction) | rad |

psi_d points from the camera position to the carrot: the route point one ``lookahead`` [m] ahead
of the robot's projection (clipped to the route's end), as the tracker's circle rule does.

Reward per step: ``progress_weight`` x the gain in progress along the route [m] (forward only:
going back is paid back first) - ``cross_weight`` x the cross-track distance [m] x the step's
duration [s]; + ``reach_bonus`` when reached; - ``fall_penalty`` when fallen.
Termination: reached (progress within ``reach_tolerance`` [m] of the end), fell (the centre went
into the terrain) or, with ``stuck_time`` set, stuck (the progress gained less than ``stuck_progress``
[m] in the last ``stuck_time`` [s]: the closed loop's stuck watchdog, echinus.control.events, on the
true progress). Truncation: ``max_time`` [s] of simulated time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.terrain import Terrain
from echinus.util import validation as v
from echinus.util.quat import quat_mul

OBS_SIZE = 9


@dataclass(frozen=True)
class RouteTask:
    """A straight route of ``length`` [m] from ``start`` at ``heading`` [rad], and the reward terms."""

    length: float = 2.0
    heading: float = 0.0
    start: tuple[float, float] = (0.0, 0.0)
    lookahead: float = 0.20592  # [m] the tracker's (RobotSpec.radius of paper12)
    reach_tolerance: float = 0.05  # [m]
    max_time: float = 120.0  # [s]
    progress_weight: float = 100.0  # per m
    cross_weight: float = 10.0  # per m s
    reach_bonus: float = 10.0
    fall_penalty: float = 10.0
    imu_noise: float = 0.005  # [rad] std of the attitude error about each axis
    camera_noise: float = 0.002  # [m] std of each coordinate
    stuck_time: float | None = None  # [s] None: no stuck rule
    stuck_progress: float = 0.05  # [m]

    def __post_init__(self) -> None:
        v.positive(self.length, "length", unit="m")
        v.positive(self.lookahead, "lookahead", unit="m")
        v.positive(self.max_time, "max_time", unit="s")
        v.nonneg(self.imu_noise, "imu_noise")
        v.nonneg(self.camera_noise, "camera_noise")
        if self.stuck_time is not None:
            v.positive(self.stuck_time, "stuck_time", unit="s")
        v.positive(self.stuck_progress, "stuck_progress", unit="m")

    @property
    def direction(self) -> NDArray[np.float64]:
        return np.array([math.cos(self.heading), math.sin(self.heading)])

    def route_frame(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(along, left) [m] of (B, 2) world points."""
        d = xy - np.asarray(self.start)
        u = self.direction
        return d @ u, d @ np.array([-u[1], u[0]])

    def observe(self, rng: np.random.Generator, xy: NDArray[np.float64],
                quats: NDArray[np.float64]) -> NDArray[np.float32]:
        """The (B, 9) observations of robots at (B, 2) positions with (B, 4) attitudes (sensor noise
        drawn from ``rng``)."""
        b = xy.shape[0]
        cam = xy + rng.normal(0.0, self.camera_noise, size=(b, 2)) if self.camera_noise else xy
        q = quats
        if self.imu_noise:  # a small rotation about a random axis, applied in the world frame
            rv = rng.normal(0.0, self.imu_noise, size=(b, 3))
            ang = np.linalg.norm(rv, axis=1, keepdims=True)
            axis = rv / np.maximum(ang, 1e-300)
            err = np.concatenate([np.cos(ang / 2), np.sin(ang / 2) * axis], axis=1)
            q = quat_mul(err, q)
            q = q / np.linalg.norm(q, axis=1, keepdims=True)
        along, left = self.route_frame(cam)
        big = self.length + 10.0  # stay inside the observation space (obs_bounds)
        along, left = np.clip(along, -big, big), np.clip(left, -big, big)
        s = np.clip(along + self.lookahead, 0.0, self.length)
        carrot = np.asarray(self.start) + s[:, None] * self.direction
        delta = carrot - cam
        psi = np.arctan2(delta[:, 1], delta[:, 0])
        err_h = (psi - self.heading + math.pi) % (2 * math.pi) - math.pi
        out = np.concatenate([q, along[:, None], left[:, None], np.cos(psi)[:, None], np.sin(psi)[:, None],
                              err_h[:, None]], axis=1)
        return out.astype(np.float32)

    def reward(self, best: NDArray[np.float64], xy: NDArray[np.float64], fell: NDArray[np.bool_],
               period: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """(reward, new best progress, reached) for robots now at ``xy`` whose best progress so far
        [m] was ``best``."""
        along, left = self.route_frame(xy)
        prog = np.clip(along, 0.0, self.length)
        new_best = np.maximum(best, prog)
        reached = new_best >= self.length - self.reach_tolerance
        r = (self.progress_weight * (new_best - best) - self.cross_weight * np.abs(left) * period
             + self.reach_bonus * reached - self.fall_penalty * fell)
        return r, new_best, reached & ~fell

    def stuck(self, best: NDArray[np.float64], mark: NDArray[np.float64], mark_t: NDArray[np.float64],
              t: NDArray[np.float64]) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64]]:
        """(stuck, new mark, new mark time) of robots whose progress is ``best`` [m] at episode time ``t``
        [s]: the mark moves to ``best`` (at ``t``) whenever it gained ``stuck_progress``; stuck = the mark
        is older than ``stuck_time``. Never stuck without a ``stuck_time``."""
        gained = best >= mark + self.stuck_progress
        mark, mark_t = np.where(gained, best, mark), np.where(gained, t, mark_t)
        if self.stuck_time is None:
            return np.zeros(best.shape, dtype=bool), mark, mark_t
        return t - mark_t > self.stuck_time + 1e-9, mark, mark_t


class FallCheck:
    """Fallen = the centre is inside the terrain (signed distance < 0), as the closed loop judges
    it; the compiled terrain is built once, and a batch on one terrain is one query."""

    def __init__(self, terrain: Terrain) -> None:
        from echinus import _core

        self._query = _core.terrain_query
        self._core = terrain._to_core()

    def __call__(self, centres: NDArray[np.float64]) -> NDArray[np.bool_]:
        d, _ = self._query(self._core, np.ascontiguousarray(np.atleast_2d(centres), dtype=np.float64))
        return np.asarray(d) < 0.0


def pose(world: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(position [m], orientation quaternion) of a World (read straight from the core: no State
    snapshot) or of any plant with ``state``."""
    core = getattr(world, "_w", None)
    if core is not None:
        return np.asarray(core.position), np.asarray(core.orientation)
    st = world.state
    return st.position, st.orientation


def obs_bounds(length: float) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The observation Box's bounds (positions: the route plus 10 m on every side)."""
    big = length + 10.0
    lo = np.array([-1, -1, -1, -1, -big, -big, -1, -1, -math.pi], dtype=np.float32)
    hi = np.array([1, 1, 1, 1, big, big, 1, 1, math.pi], dtype=np.float32)
    return lo, hi


__all__ = ["OBS_SIZE", "FallCheck", "RouteTask", "obs_bounds", "pose"]


def check_action(action: Any, shape: tuple[int, ...], what: str = "action") -> NDArray[np.float64]:
    """An action as float64 of exactly ``shape`` (the action space's), finite: anything else is a
    ValueError naming the expected shape (a (12,) where (2,) is meant is not reshaped or broadcast)."""
    try:
        a = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {action!r} is not a numeric array of shape {shape}") from None
    if a.shape != tuple(shape):
        raise ValueError(f"{what} has shape {a.shape}; the action space expects shape {tuple(shape)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} = {a.tolist()} must be finite")
    return a.copy()


def not_reset(env: str) -> RuntimeError:
    return RuntimeError(f"{env}.step() before reset(): call reset() first (Gymnasium's order)")


MAX_NUM_ENVS = 65_536  # robots of a vector env: its per-robot arrays are allocated at once


def check_timing(dt: Any, action_period: Any, settle: Any) -> tuple[float, int, int]:
    """An env's time step [s] in (0, 0.002], its action period [s] in [dt, 3600] (a whole number of steps,
    at least one: a shorter period stepped nothing) and settling time [s] in [0, 3600]: (dt, steps per
    action, settling steps), each refused by name before anything is built."""
    from echinus.util import validation as v

    dt = v.in_range(dt, "dt", 0.0, 0.002, lo_open=True, unit="s")
    period = v.in_range(action_period, "action_period", dt, 3600.0, unit="s")
    return dt, int(round(period / dt)), int(round(v.in_range(settle, "settle", 0.0, 3600.0, unit="s") / dt))


def check_robot(robot: Any) -> Any:
    from echinus.model.robot import RobotSpec

    if robot is None:
        return RobotSpec.paper12()
    if not isinstance(robot, RobotSpec):
        raise TypeError(f"robot = {robot!r} must be a RobotSpec (e.g. RobotSpec.preset('paper12')), not "
                        f"{type(robot).__name__}")
    return robot
