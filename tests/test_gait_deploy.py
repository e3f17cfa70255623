"""Open-loop gaits on the robot (issue 25): a gait file streamed as LEGS frames through the real bridge
(hw.leg_stream.run_legs) to the SIL robot on a pseudo-terminal agrees with ``replay --plant sil`` (the same
frames in process) and with the pure replay; a stalled stream stops the legs within the failsafe time; a
robot older than protocol 5 is refused before anything moves. Skips without avr-gcc, libsimavr or pyserial."""

from __future__ import annotations

import json
import pathlib
import time

import numpy as np
import pytest

from echinus.cli import main
from echinus.control.controller import ClosedLoopController
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import generate_gait, replay_gait
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.hw import firmware as fwm
from echinus.hw import leg_stream as LS
from echinus.hw import sil
from echinus.hw import wire as P
from echinus.model.robot import RobotSpec
from echinus.sim.plants import make_plant

SPEC = RobotSpec.paper12()


@pytest.fixture(scope="module")
def gait() -> GaitFile:
    """4 s of the closed loop on the nominal model along a 0.3 m line, as a gait file (`echinus gait`)."""
    g, _ = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, Route.line(0.3)), timeout=4.0)
    return g


def _sim_clock(robot: sil.PtyRobot, wall_s: float) -> object:
    end = time.monotonic() + wall_s

    def clock() -> float:  # the bridge on the robot's simulated time, however loaded the host is
        assert robot.error is None and time.monotonic() < end, robot.error
        return robot.time
    return clock


def test_gait_through_the_bridge_agrees_with_replay_on_sil(pty_firmware: tuple[pathlib.Path, pathlib.Path],
                                                           gait: GaitFile) -> None:
    """Measured (12 s gait of a 0.5 m line, two runs, AMD EPYC 2 vCPUs under load 8-12): bridge vs in-process
    SIL replay at most 4.3 mm apart (1.9 mm at the end); SIL replay vs pure replay at most 5.0 mm (0.5 mm at
    the end: the 2.9 ms the frame takes on the wire and the 1/800 PWM steps). Tolerance 1 cm for both."""
    ref = LS.replay_sil(gait, make_plant("nominal", SPEC), sensors=SensorConfig(), seed=0,
                        firmware=fwm.Firmware(*pty_firmware))
    assert ref.extra["faults_seen"] in ([], ["imu_silent"]) and ref.extra["update_cycles"]["update"]["max"] <= 16000
    pure = replay_gait(make_plant("nominal", SPEC), gait)
    assert np.max(np.linalg.norm(pure.position[:, :2] - ref.position[:, :2], axis=1)) < 0.01
    with sil.PtyRobot(firmware=fwm.Firmware(*pty_firmware), seed=0, initial=gait.initial) as robot:
        res = LS.run_legs(robot.port, LS.GaitPlayer(gait), SPEC, clock=_sim_clock(robot, 120.0),
                          timeout=gait.duration + 2.0)
        pos = np.array(robot.positions)
    # The host streams in real time beside the simulated robot: at load 9-13 (other builds on the 2 vCPUs)
    # 375 of 400 frames went out (94 %), with no stale legs and the path within tolerance; 90 % keeps the
    # check that the stream kept up without failing on a loaded machine.
    assert res.outcome == "done" and res.commands is not None and len(res.commands) >= 0.90 * gait.ticks
    assert res.bad_frames == 0 and all(t["legs_stale"] == 0 for t in res.telemetry)
    assert sum(t["mode"] == "legs" for t in res.telemetry) > 0.9 * gait.duration * 100  # 100 Hz telemetry
    t = ref.time + res.clock_start  # the stream started at clock_start of the robot's time
    xy = np.column_stack([np.interp(t, pos[:, 0], pos[:, 1]), np.interp(t, pos[:, 0], pos[:, 2])])
    gap = np.linalg.norm(xy - ref.position[:, :2], axis=1)
    print(f"\nbridge vs replay_sil over {gait.duration:g} s: max {1e3 * gap.max():.2f} mm, end {1e3 * gap[-1]:.2f} mm; "
          f"travel {1e3 * np.linalg.norm(ref.position[-1, :2] - ref.position[0, :2]):.0f} mm")
    assert np.linalg.norm(ref.position[-1, :2] - ref.position[0, :2]) > 0.05  # it rolled
    assert gap.max() < 0.01


class _Stall:
    """A leg controller that hangs at tick 30 (a host stuck for 0.6 s of the robot's time), then streams
    stopped legs for 0.3 s more (the bridge reads the telemetry sent meanwhile) and ends."""

    def __init__(self, robot: sil.PtyRobot) -> None:
        self.robot, self.hung_at, self.sent_at = robot, None, 0.0

    def __call__(self, state: LS.StreamState) -> np.ndarray | None:
        if state.tick < 30:
            self.sent_at = self.robot.time  # the robot's time as the last frame before the hang goes out
        if state.tick == 30:
            self.hung_at = self.robot.time
            while self.robot.time < self.hung_at + 0.6:
                time.sleep(0.005)
        if self.hung_at is not None and self.robot.time > self.hung_at + 0.9:
            return None
        return np.full(SPEC.n_legs, SPEC.leg_speed if state.tick < 30 else 0.0)


def test_a_stalled_stream_stops_the_legs_through_the_bridge(pty_firmware: tuple[pathlib.Path, pathlib.Path]) -> None:
    with sil.PtyRobot(firmware=fwm.Firmware(*pty_firmware), seed=0) as robot:
        ctl = _Stall(robot)
        res = LS.run_legs(robot.port, ctl, SPEC, clock=_sim_clock(robot, 60.0), timeout=5.0)
    tel = res.telemetry
    assert ctl.hung_at is not None and max(t["legs_seq"] for t in tel) > 30  # a newer frame restarted it
    assert any(t["mode"] == "legs" and any(d != 0 for d in t["duty"]) for t in tel)
    stopped = [t for t in tel if "legs_silent" in t["faults"]]
    assert all(t["legs_seq"] == 29 for t in stopped)
    assert stopped and all(d == 0 for t in stopped for d in t["duty"]) and stopped[0]["mode"] == "idle"
    # Timed from the last frame (29) going out, not from the hang: on a loaded machine the host may call tick 30
    # more than one tick later. The frame is in 2.9 ms (+ the pty's 5 ms chunk) after it was sent, the legs stop
    # 200 ms after it is in, the next 20 ms telemetry frame reports it; 10 ms more for the host's own write.
    late = stopped[0]["time_ms"] * 1e-3 - ctl.sent_at  # the chip's clock is the robot's (both from reset)
    print(f"\nstalled stream: legs_silent reported {1e3 * late:.0f} ms after the last frame was sent")
    assert P.LEGS_TIMEOUT - 1e-3 <= late <= P.LEGS_TIMEOUT + 0.003 + 0.008 + 0.02 + 0.01 + 1e-3


class _OldRobot:
    """A serial-like robot of protocol 4: its PONG only echoes."""

    def __init__(self) -> None:
        self.out = b""
        self.gaits = 0

    def write(self, b: bytes) -> None:
        (f,) = P.FrameDecoder().feed(b)
        self.gaits += f.type == P.MSG_GAIT
        if f.type == P.MSG_PING:
            self.out += P.encode_frame(P.MSG_PONG, f.seq, f.payload)

    def read(self, n: int) -> bytes:
        out, self.out = self.out, b""
        return out


def test_a_robot_older_than_protocol_5_is_refused() -> None:
    port = _OldRobot()
    with pytest.raises(P.ProtocolVersionError, match="robot speaks protocol 4 or older.*this host protocol 5.*"
                       "LEGS.*flash the firmware"):
        LS.run_legs(port, lambda s: np.zeros(SPEC.n_legs), SPEC, timeout=1.0)


def test_a_robot_older_than_protocol_5_is_refused_in_closed_loop_too() -> None:
    """run_robot PINGs before its GAIT: the version error, not a telemetry decoder's at the first frame."""
    from echinus.hw import bridge
    port = _OldRobot()
    with pytest.raises(P.ProtocolVersionError, match="robot speaks protocol 4 or older.*this host protocol 5"):
        bridge.run_robot(port, Route.line(0.3), None, timeout=1.0)  # type: ignore[arg-type]
    assert port.gaits == 0  # refused before the GAIT


def test_replay_cli_on_sil_and_robot_cli_with_a_gait(pty_firmware: tuple[pathlib.Path, pathlib.Path],
                                                     gait: GaitFile, tmp_path: pathlib.Path) -> None:
    short = GaitFile(gait.robot, gait.tick_period, gait.commands[:100], gait.leg_lengths[:100], gait.initial, gait.meta)
    csv, _ = short.write(tmp_path / "gait.csv")
    assert main(["replay", str(csv), "--plant", "sil", "--out", str(tmp_path / "replay"), "--no-html", "--quiet"]) == 0
    summary = json.loads((tmp_path / "replay" / "summary.json").read_text())
    assert summary["firmware"]["update_cycles"]["update"]["max"] <= 16000
    with sil.PtyRobot(firmware=fwm.Firmware(*pty_firmware), seed=0, initial=short.initial) as robot:
        rc = main(["robot", "--port", robot.port, "--gait", str(csv), "--out", str(tmp_path / "robot"), "--mcap"])
    assert rc == 0
    s = json.loads((tmp_path / "robot" / "summary.json").read_text())
    assert s["controller"] == "open" and s["outcome"] == "done" and s["gait_file"] == str(csv)
    assert (tmp_path / "robot" / "trajectory.csv").is_file() and (tmp_path / "robot" / "run.mcap").is_file()
