"""The IMU-to-camera yaw alignment on a real robot (docs/control.md, "Yaw alignment"): the host runs the
estimator (echinus.control.yaw_align.YawAlign) on what the robot reports and sends each new estimate as
YAW_ALIGN (docs/protocol.md), as ``hw.sil.SilDrive`` does inside the SIL loop.

The robot reports its attitude in TELEMETRY (the attitude the law used: the raw IMU's); each frame is one
odometry step of the estimator (the rotation between consecutive attitudes, a rolling move), its tick the
telemetry period. A position fix is a camera frame: captured ``camera_latency`` before it reached the
host, it is matched with the odometry of the telemetry frame read that long before the newest one. Both
are stamped with the host clock (a telemetry frame is in 5 ms after it was sent, a small error against
the windows of ~0.15 m of travel the estimator compares).
"""

from __future__ import annotations

import math
from typing import Any

from echinus.control.yaw_align import YawAlign, YawAlignParams
from echinus.hw import wire as P
from echinus.model.robot import RobotSpec

YAW_LIMIT = 3.1415  # [rad] float32(pi) rounds above pi; the firmware refuses |yaw| >= 3.14159265f


class HostYawAlign:
    """``telemetry(t, host_time)`` at every TELEMETRY frame, ``fix(xy, host_time)`` at every position
    sample; ``fix`` returns the new estimate [rad] to send as YAW_ALIGN (kept inside the frame's open
    range), else None. ``sent`` lists every estimate returned; ``estimate`` the newest (None before the
    first accepted window). Disabled params: never an estimate."""

    def __init__(self, params: YawAlignParams, spec: RobotSpec, camera_latency: float,
                 telemetry_period: float = 0.01) -> None:
        self.tick, self.latency = float(telemetry_period), float(camera_latency)
        self.est = YawAlign(params, spec.rest_height(), self.latency, self.tick) if params.enabled else None
        self.t: float | None = None  # host time of the newest telemetry frame fed
        self.sent: list[float] = []

    @property
    def estimate(self) -> float | None:
        return None if self.est is None else self.est.estimate

    def telemetry(self, t: P.Telemetry, host_time: float) -> None:
        if self.est is None or t.faults & P.FAULT_IMU_SILENT:
            return
        self.est.imu(t.attitude)
        self.t = float(host_time)

    def fix(self, xy: Any, host_time: float) -> float | None:
        if self.est is None or self.t is None:
            return None
        if not self.est.frame(float(host_time) - self.latency, xy, self.t, self.tick):
            return None
        yaw = min(YAW_LIMIT, max(-YAW_LIMIT, math.remainder(float(self.est.x), 2 * math.pi)))
        self.sent.append(yaw)
        return yaw


__all__ = ["HostYawAlign"]
