"""The IMU-to-camera yaw alignment (docs/control.md, "Yaw alignment"): the host's online estimate of the
IMU's yaw off the camera's world frame, from what the robot senses only.

The IMU's yaw reference (magnetic north, power-up) need not be the camera's, and it drifts; an IMU that
reads q_z(A) q_true makes the law roll the robot A off the heading the tracker asks for. The estimator:

- **odometry**: at every control tick the rotation between the last two IMU readings, dq = q (x)
  conj(q_prev), as a rolling move (gait.hpp step 1: a roll by the angle a about a horizontal axis moves
  the centre by h a perpendicular to it): D += (a_y, -a_x), in centre heights and in the IMU's frame;
- **measurement**: over each window of at least ``window`` [m] of camera-measured travel d (frame to
  frame; the odometry of a frame's capture tick, looked up past the camera's latency), the angle z from
  d to the odometry's displacement dD, taken only when the travels agree: ratio_min h |dD| <= |d| <=
  ratio_max h |dD| (h = the robot's rest height; a slip, a push or a frozen IMU fails this);
- **filter**: a scalar Kalman filter on the angle: the first accepted window sets the estimate; then a
  random walk of ``process`` [rad / sqrt(s)] between windows (the IMU's drift) and a measurement std of
  ``noise`` x window / |d| [rad].

The estimate is applied as the firmware applies a YAW_ALIGN frame (docs/protocol.md): the law gets the
heading psi + A with the raw attitude, H(psi + A)^T R(q_z(A) q) = H(psi)^T R(q), i.e. it sees the attitude
rotated back by the estimate. ``YawAlign`` is the readable reference of yaw_align.hpp's ``YawAlign``, operation
for operation (tests/test_yaw_align.py checks the two loops bit-equal).

C++ twin: cpp/include/echinus/yaw_align.hpp (the compiled YawAlign, operation for operation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from echinus.util import defaults as D
from echinus.util import validation as v

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class YawAlignParams:
    """enabled; window [m] > 0; noise_deg [deg] > 0 (one window's angle std at ``window`` of travel);
    process_deg [deg / sqrt(s)] > 0 (random walk of the offset); ratio_min, ratio_max (0 < min < max):
    the accepted camera travel / odometry travel. Defaults: [yaw_align] of defaults.toml."""

    enabled: bool = D.YAW_ALIGN["enabled"]
    window: float = D.YAW_ALIGN["window"]
    noise_deg: float = D.YAW_ALIGN["noise_deg"]
    process_deg: float = D.YAW_ALIGN["process_deg"]
    ratio_min: float = D.YAW_ALIGN["ratio_min"]
    ratio_max: float = D.YAW_ALIGN["ratio_max"]

    def __post_init__(self) -> None:
        object.__setattr__(self, "enabled", v.boolean(self.enabled, "yaw_align.enabled"))
        v.in_range(self.window, "yaw_align.window", 0.0, 10.0, lo_open=True, unit="m")
        v.in_range(self.noise_deg, "yaw_align.noise_deg", 0.0, 180.0, lo_open=True, unit="deg")
        v.in_range(self.process_deg, "yaw_align.process_deg", 0.0, 180.0, lo_open=True, unit="deg/sqrt(s)")
        v.in_range(self.ratio_min, "yaw_align.ratio_min", 0.0, 1.0, lo_open=True)
        v.in_range(self.ratio_max, "yaw_align.ratio_max", 1.0, 100.0)

    @classmethod
    def off(cls) -> YawAlignParams:
        return cls(enabled=False)

    def core_args(self, height: float) -> tuple[Any, ...]:
        """The arguments of ``_core.Loop.set_yaw_align`` (SI units: m, rad, rad / sqrt(s))."""
        return (bool(self.enabled), float(self.window), math.radians(self.noise_deg), math.radians(self.process_deg),
                float(self.ratio_min), float(self.ratio_max), float(height))

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, table: Any, source: str | None = None) -> YawAlignParams:
        """A [yaw_align] table (every key optional)."""
        if not isinstance(table, dict):
            raise v.ConfigError(f"{v.where(source, 'yaw_align')} must be a table")
        v.known_keys(table, set(cls.__dataclass_fields__), "yaw_align", source)
        vals: dict[str, Any] = {k: (v.boolean(x, "yaw_align.enabled", source) if k == "enabled"
                                    else v.finite(x, f"yaw_align.{k}", source)) for k, x in table.items()}
        try:
            return cls(**vals)
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None


class YawAlign:
    """The estimator (yaw_align.hpp's ``YawAlign``): ``imu(q)`` at every control tick, then ``frame(tc, p, t,
    tick)`` for a camera frame captured at tc [s] at p that arrived at that tick (t [s]); ``frame``
    returns True when the estimate changed. ``estimate`` [rad] (None before the first window)."""

    def __init__(self, params: YawAlignParams, height: float, latency: float, tick: float) -> None:
        self.window, self.noise, self.process = params.window, math.radians(params.noise_deg), math.radians(
            params.process_deg)
        self.ratio_min, self.ratio_max, self.height = params.ratio_min, params.ratio_max, float(height)
        self.m = max(1, math.ceil(latency / tick) + 4)  # the ring of the last ticks' odometry
        self.ring = np.zeros((self.m, 2))
        self.n = self.windows = self.used = 0
        self.q_prev: Any = None
        self.odo = [0.0, 0.0]
        self.anchor: tuple[float, float, float, float] | None = None
        self.x, self.p, self.t_last = 0.0, 0.0, 0.0
        self.ready = False

    @property
    def estimate(self) -> float | None:
        return self.x if self.ready else None

    def imu(self, q: Any) -> None:
        if self.q_prev is not None:
            o = self.q_prev
            q0, q1, q2, q3 = float(q[0]), float(q[1]), float(q[2]), float(q[3])
            dw = q0 * o[0] + q1 * o[1] + q2 * o[2] + q3 * o[3]
            dx = -q0 * o[1] + q1 * o[0] - q2 * o[3] + q3 * o[2]
            dy = -q0 * o[2] + q1 * o[3] + q2 * o[0] - q3 * o[1]
            ax = -(dx + dx) if dw < 0.0 else dx + dx
            ay = -(dy + dy) if dw < 0.0 else dy + dy
            self.odo = [self.odo[0] + ay, self.odo[1] - ax]
        self.q_prev = [float(x) for x in q]
        self.ring[self.n % self.m] = self.odo
        self.n += 1

    def frame(self, tc: float, p: Any, t: float, tick: float) -> bool:
        lag = math.floor((t - tc) / tick + 1e-6)
        if lag < 0 or lag >= self.m or lag >= self.n:
            return False
        d0, d1 = (float(x) for x in self.ring[(self.n - 1 - lag) % self.m])
        px, py = float(p[0]), float(p[1])
        if self.anchor is None:
            self.anchor = (px, py, d0, d1)
            return False
        cx, cy = px - self.anchor[0], py - self.anchor[1]
        dist = math.sqrt(cx * cx + cy * cy)
        if dist < self.window:
            return False
        ex, ey = d0 - self.anchor[2], d1 - self.anchor[3]
        roll = math.sqrt(ex * ex + ey * ey) * self.height
        self.anchor = (px, py, d0, d1)
        self.windows += 1
        if not (dist >= self.ratio_min * roll and dist <= self.ratio_max * roll):
            return False
        self.used += 1
        z = math.atan2(cx * ey - cy * ex, cx * ex + cy * ey)
        r = self.noise * self.window / dist
        big_r = r * r
        if not self.ready:
            self.x, self.p, self.ready = z, big_r, True
        else:
            self.p = self.p + self.process * self.process * (tc - self.t_last)
            k = self.p / (self.p + big_r)
            self.x = math.remainder(self.x + k * math.remainder(z - self.x, TWO_PI), TWO_PI)
            self.p = (1.0 - k) * self.p
        self.t_last = tc
        return True


__all__ = ["YawAlign", "YawAlignParams"]
