"""The IMU-to-camera yaw alignment on a real robot's bridge (issue 25): ``hw.bridge.run_robot`` runs the
estimator on the robot's telemetry and the position fixes and sends YAW_ALIGN; shown on the SIL robot on a
pseudo-terminal with its IMU 30 deg off the camera's frame. Skips without avr-gcc, libsimavr or pyserial."""

from __future__ import annotations

import dataclasses
import math
import pathlib
import time
from typing import Any

import numpy as np

from echinus.control.routes import Route
from echinus.control.yaw_align import YawAlignParams
from echinus.hw import bridge, sil, sources
from echinus.hw import firmware as fwm
from echinus.hw import wire as P
from echinus.util.quat import quat_mul

YAW = math.radians(30.0)


class YawedImu:
    """The IMU of echinus.sim.faults.YawMisalignment: it reads q_z(yaw) (x) q_true."""

    def __init__(self, imu: Any, yaw: float) -> None:
        self.imu, self.qz = imu, np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])

    def read(self, t: float, q: Any) -> Any:
        r = self.imu.read(t, q)
        return None if r is None else dataclasses.replace(r, value=quat_mul(self.qz, r.value))


def _run(pty_firmware: tuple[pathlib.Path, pathlib.Path], params: YawAlignParams) -> tuple[bridge.BridgeResult, Any]:
    feed = sources.UdpSource("127.0.0.1", 0)
    robot = sil.PtyRobot(udp_target=feed.address, firmware=fwm.Firmware(*pty_firmware), seed=0)
    robot.robot.imu = YawedImu(robot.robot.imu, YAW)
    with robot:
        end = time.monotonic() + 240.0

        def clock() -> float:
            assert robot.error is None and time.monotonic() < end, robot.error
            return robot.time

        res = bridge.run_robot(robot.port, Route.line(1.5), feed, timeout=30.0, clock=clock, yaw_align=params)
        pos = np.array(robot.positions)
    feed.close()
    return res, pos


def test_run_robot_aligns_an_imu_30_deg_off(pty_firmware: tuple[pathlib.Path, pathlib.Path]) -> None:
    res, pos = _run(pty_firmware, YawAlignParams())
    """Measured (AMD EPYC, 2 vCPUs, load ~8): 11 estimates in 40 s, 32.9 deg first, then 28.8-31.7 deg."""
    res, pos = _run(pty_firmware, YawAlignParams())
    sent = np.degrees(res.yaw_align_sent)
    print(f"\nYAW_ALIGN sent [deg]: {np.round(sent, 1).tolist()}; progress {res.progress:.2f} m; "
          f"max |y| {1e2 * np.max(np.abs(pos[:, 2])):.1f} cm")
    assert len(sent) >= 3 and len(res.yaw_align_ack) >= 3 and all(a == P.ACK_OK for a in res.yaw_align_ack)
    assert abs(sent[-1] - 30.0) < 5.0 and all(abs(x - 30.0) < 10.0 for x in sent)  # it found the IMU's offset
    assert res.progress > 0.3  # [m] and the robot went on along the line


def test_host_yaw_align_disabled_sends_none() -> None:
    from echinus.hw.host_yaw import HostYawAlign
    from echinus.model.robot import RobotSpec

    off = HostYawAlign(YawAlignParams.off(), RobotSpec.paper12(), 0.05)
    t = P.Telemetry(0, 0, 0, 1, 0, np.array([1.0, 0, 0, 0]), 0.0, np.zeros(12), np.zeros(12), 0, 0, 0)
    off.telemetry(t, 0.0)
    assert off.fix((1.0, 0.0), 0.1) is None and off.estimate is None
