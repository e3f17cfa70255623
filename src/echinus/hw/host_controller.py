"""The closed loop on the host (docs/learning.md "On the robot"): the tracker and a leg-speed law, the learned
policy (echinus.control.policy.PolicyLaw) or the gait law, run by the host as a leg controller of
``hw.leg_stream.run_legs``, its leg speeds streamed as LEGS frames (protocol 5) at the law's 100 Hz.

Each tick it does what the simulated loop does at a control tick (control.reference.run_reference): a new
position fix replans the heading (the tracker, Fig. 6) and feeds the camera progress watchdog (a kick
request starts a kick in the law's state); then the newest TELEMETRY's attitude (the raw IMU's, 100 Hz)
runs the law for the time since the last tick. The IMU-to-camera yaw alignment (hw.host_yaw) runs on the
same telemetry and fixes, and its estimate is applied by the host's law (no YAW_ALIGN: the firmware's law
is not running). The legs stand still before the first fix, while the IMU is silent and when the fixes
stop for ``stale`` seconds (as ``run_robot`` sends STOP then); the run ends (the controller returns None,
outcome "reached") when the tracker is done.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.reference import kick
from echinus.control.routes import Route
from echinus.control.sensors import Reading, SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.hw import wire as P
from echinus.hw.host_yaw import HostYawAlign
from echinus.hw.leg_stream import StreamState
from echinus.model.robot import RobotSpec


class HostController:
    """``controller(state) -> speeds | None`` for ``run_legs``: the tracker along ``path`` and ``policy`` (a
    ``PolicyParams``; its [gait] is the law underneath) or, without one, the gait law ``gait``. ``rate``
    [Hz]: the stream's tick rate; the law's dt is the time between the ticks it ran, ``tick_dt`` [s] a tick
    (default 1 / rate). ``wait_for_fix``: the legs stand still until the first position fix (False: the
    law runs from the first tick on the path's initial heading, as the simulated loop does). ``cpu_us``:
    the host CPU time of each tick [us] (this thread's: the controller, not the rest of the bridge)."""

    def __init__(self, spec: RobotSpec, path: Route, policy: Any = None, gait: GaitParams | None = None,
                 rate: float = 100.0, yaw_align: YawAlignParams | None = None, camera_latency: float | None = None,
                 stale: float = 0.5, lookahead: float | None = None, tick_dt: float | None = None,
                 wait_for_fix: bool = True) -> None:
        self.spec, self.rate, self.stale = spec, float(rate), float(stale)
        self.tick_dt = 1.0 / self.rate if tick_dt is None else float(tick_dt)
        self.wait_for_fix = wait_for_fix
        g = policy.gait if policy is not None else (gait if gait is not None else GaitParams())
        ya = yaw_align if yaw_align is not None else YawAlignParams()
        self.ctl = ClosedLoopController(spec, path, g, lookahead=lookahead, yaw_align=ya, policy=policy)
        self.ctl.reset()
        latency = SensorConfig().camera_latency if camera_latency is None else camera_latency
        self.align = HostYawAlign(ya, spec, latency, 1.0 / self.rate)
        self.outcome: str | None = None
        self.cpu_us: list[float] = []
        self.heading: list[tuple[float, float]] = []  # (host time, heading) at each fix
        self._fix: tuple[float, float, float] | None = None
        self._fix_at: float | None = None
        self._tel_seq: int | None = None
        self._tick: int | None = None
        self._zero = np.zeros(spec.n_legs)

    @property
    def law(self) -> Any:
        """The leg-speed law the host runs (PolicyLaw or Gait)."""
        return self.ctl.law

    def __call__(self, state: StreamState) -> NDArray[np.float64] | None:
        c0 = time.thread_time_ns()
        try:
            return self._tick_once(state)
        finally:
            self.cpu_us.append((time.thread_time_ns() - c0) * 1e-3)

    def _tick_once(self, state: StreamState) -> NDArray[np.float64] | None:
        ctl = self.ctl
        tel = state.telemetry
        if tel is not None and tel.seq != self._tel_seq:  # the estimator's odometry: one step per frame
            self._tel_seq = tel.seq
            self.align.telemetry(tel, state.time)
        if state.position is not None and state.position is not self._fix:
            self._fix, self._fix_at = state.position, state.time
            t_s, x, y = state.position
            xy = np.array([x, y])
            ctl.on_camera(Reading(t_s, xy, state.time))
            self.heading.append((state.time, ctl.heading))
            if ctl.kick_request:
                kick(ctl.law.state, ctl.gait)
                ctl.kick_request = False
            yaw = self.align.fix(xy, state.time)
            if yaw is not None:
                ctl.align(yaw)
            if ctl.done:
                self.outcome = "reached"
                return None
        dt = self.tick_dt * (state.tick - self._tick if self._tick is not None else 1)
        self._tick = state.tick
        no_fix = self._fix_at is None if self.wait_for_fix else False
        stale = self._fix_at is not None and state.time - self._fix_at > self.stale
        if no_fix or stale or tel is None or tel.faults & P.FAULT_IMU_SILENT:
            return self._zero
        u = ctl.on_imu(Reading(tel.time_ms * 1e-3, tel.attitude, state.time), dt)
        v = self.spec.leg_speed
        return np.clip(np.nan_to_num(np.asarray(u, dtype=np.float64)), -v, v)

    def cost(self) -> dict[str, float]:
        """Host CPU time per tick [us]: mean, median, 99th percentile and max over the ticks run."""
        c = np.asarray(self.cpu_us[1:] if len(self.cpu_us) > 1 else self.cpu_us)  # the first imports/warms up
        if not len(c):
            return {"ticks": 0, "mean_us": math.nan, "median_us": math.nan, "p99_us": math.nan, "max_us": math.nan}
        return {"ticks": int(len(c)), "mean_us": float(c.mean()), "median_us": float(np.median(c)),
                "p99_us": float(np.percentile(c, 99)), "max_us": float(c.max())}


__all__ = ["HostController"]
