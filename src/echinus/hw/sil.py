"""Software in the loop: the robot's real firmware (firmware/, an atmega2560 ELF) run on simavr against
the echinus simulator (docs/firmware.md).

The chain is the prototype's (paper Sec. 2.2, Fig. 3) with the hardware replaced by simulations:

    simulator attitude --Imu (noise, drift)--> WitMotion 0x53 + 0x59 packets --UART1--> firmware
    simulator x, y --Camera--> Tracker (Fig. 6) --HEADING frames (echinus.hw.wire)--UART0--> firmware
    firmware: gait law (cpp/include/echinus/gait.hpp, float) --> PWM + direction pins (firmware/src/pins.h)
    harness (firmware/sil/harness.c) reads the pins back --> leg speeds = duty * leg_speed --> simulator

The harness is a C shared library over libsimavr (the instruction loop stays in C) loaded with ctypes.
``run_sil`` is the one closed loop (``echinus.control.loop.run_closed_loop``, engine.hpp) with the gait law
replaced by the firmware behind the loop's Drive interface (``SilDrive``): the same sensors, tracker,
events, plant options (dt, terrain) and outcomes (the same fell rule) as every other plant; it returns
the same ``Run`` record. ``PtyRobot`` serves the firmware's host UART on a
pseudo-terminal in real time (for the bridge, echinus.hw.bridge, to talk to as if it were the robot).
"""

from __future__ import annotations

import os
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.loop import Run
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.hw import wire as P
from echinus.hw import wit as W
from echinus.hw.firmware import Firmware, update_cycles
from echinus.model.robot import RobotSpec
from echinus.util.validation import ConfigError


# ------------------------------------------------------------------------------------- the loop
@dataclass
class SilRobot:
    """A plant plus the firmware that drives it: the simulated robot of the prototype (plant-like:
    ``reset``, ``step``, ``state``, ``dt``, ``robot``). The IMU is simulated from the plant's true
    attitude at ``imu.rate`` and sent as WitMotion packets (``imu_packets``: "angle" 0x53, "quat" 0x59,
    in that order per sample); ``send(frame)`` writes host bytes to UART0; ``receive()`` decodes what
    the firmware sent back."""

    plant: Any
    firmware: Firmware
    imu: Any
    imu_packets: tuple[str, ...] = ("angle", "quat")
    imu_enabled: bool = True
    decoder: P.FrameDecoder = field(default_factory=P.FrameDecoder)
    last_imu: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.firmware.cycle != 0:
            raise ValueError("SilRobot needs a freshly opened Firmware (its clock is the plant's)")
        cycles = self.plant.dt * self.firmware.frequency
        self._cpstep = int(round(cycles))
        if self._cpstep < 1 or abs(self._cpstep - cycles) > 1e-6 * cycles:
            raise ConfigError(f"dt = {self.plant.dt:g} s is not a whole number of firmware clock cycles at "
                              f"{self.firmware.frequency} Hz (the chip runs dt per plant step)")
        self._t0 = 0.0

    @property
    def robot(self) -> RobotSpec:
        return self.plant.robot

    @property
    def dt(self) -> float:
        return float(self.plant.dt)

    @property
    def state(self) -> Any:
        return self.plant.state

    @property
    def time(self) -> float:
        """[s] since reset (plant and chip share it)."""
        return float(self.plant.time) - self._t0

    def reset(self, **kwargs: Any) -> None:
        """Resets the plant (kwargs of plant.reset); the chip keeps running from its reset at t = 0."""
        self.plant.reset(**kwargs)
        self._t0 = float(self.plant.time)

    def send(self, frame: bytes) -> None:
        self.firmware.write(0, frame)

    def receive(self) -> list[P.Telemetry | P.Ack | P.Frame]:
        return [P.decode(f) for f in self.decoder.feed(self.firmware.read(0))]

    def imu_bytes(self, q: NDArray[np.float64]) -> bytes:
        out = b""
        for kind in self.imu_packets:
            if kind == "angle":
                out += W.wit_angle_packet(*W.quat_to_wit_angles(q))
            elif kind == "quat":
                out += W.wit_quaternion_packet(q)
            else:
                raise ValueError(f"imu_packets: {kind!r} is unknown; allowed: angle, quat")
        return out

    def tick(self, q: NDArray[np.float64] | None, n: int) -> NDArray[np.float64]:
        """One control tick driven from outside: the IMU sample q (if any) as WitMotion packets, then n
        plant steps, the chip running dt before each and its pins giving that step's leg speeds."""
        if q is not None:
            self.last_imu = np.asarray(q, dtype=np.float64)
            if self.imu_enabled:
                self.firmware.write(1, self.imu_bytes(self.last_imu))
        u = np.zeros(self.robot.n_legs)
        for _ in range(n):
            self.firmware.run(self._cpstep)
            u = self.firmware.legs() * self.robot.leg_speed
            self.plant.step(u, 1)
        return u

    def step(self, n: int = 1) -> NDArray[np.float64]:
        """n plant steps; before each, an IMU sample if one is due, then the chip runs for dt and its pins
        become the leg speeds of the step. Returns the last leg speeds [m/s]."""
        u = np.zeros(self.robot.n_legs)
        for _ in range(n):
            t = self.time
            reading = self.imu.read(t, self.plant.state.orientation)
            if reading is not None:
                self.last_imu = reading.value
                if self.imu_enabled:
                    self.firmware.write(1, self.imu_bytes(reading.value))
            self.firmware.run(self._cpstep)
            u = self.firmware.legs() * self.robot.leg_speed
            self.plant.step(u, 1)
        return u


class SilDrive:
    """The firmware as the law of the one loop (engine.hpp's Drive interface): at every control tick a
    HEADING frame when the tracker's heading changed, the GAIT frame once the chip has booted (after
    the first tick), the IMU sample the loop formed, then ``steps`` plant steps with the chip's pins as
    the leg speeds. The yaw alignment's estimates (``align``) go as YAW_ALIGN frames at the next tick
    (the firmware adds the yaw to every heading, docs/protocol.md); the chip ACKs each (``acks``). The
    camera watchdog's kicks are not sent (the wire protocol has no KICK frame): the firmware's own
    rolling-odometry watchdog (gait.hpp) is the one that kicks."""

    def __init__(self, robot: SilRobot, gait_frame: bytes) -> None:
        self.robot, self.gait_frame = robot, gait_frame
        self.seq = 1  # the GAIT frame took 0
        self.sent: float | None = None
        self.ticks = 0
        self.telemetry: list[dict[str, Any]] = []
        self.acks: list[P.Ack] = []
        self.faults = 0
        self.yaw: float | None = None  # the yaw alignment's newest estimate not yet sent [rad]
        self.yaw_sent: list[float] = []  # every YAW_ALIGN sent [rad], in order

    def send(self, frame: bytes) -> None:
        self.robot.send(frame)
        self.seq = (self.seq + 1) & 0xFF

    def tick(self, q: NDArray[np.float64], heading: float, tick_dt: float, steps: int) -> NDArray[np.float64]:
        if self.ticks == 1:
            self.robot.send(self.gait_frame)
        if heading != self.sent:
            self.send(P.heading_frame(self.seq, heading))
            self.sent = heading
        if self.yaw is not None:
            self.send(P.yaw_align_frame(self.seq, self.yaw))
            self.yaw_sent.append(self.yaw)
            self.yaw = None
        u = self.robot.tick(q, steps)
        for m in self.robot.receive():
            if isinstance(m, P.Telemetry):
                self.faults |= m.faults if self.ticks > 20 else 0
                if m.seq % 5 == 0:
                    self.telemetry.append(m.to_dict())
            elif isinstance(m, P.Ack):
                self.acks.append(m)
        self.ticks += 1
        return np.ascontiguousarray(u, dtype=np.float64)

    def kick(self, duration: float) -> None:
        """Not sent: see the class docstring."""

    def align(self, yaw: float) -> None:
        """The yaw alignment's new estimate [rad] (in [-pi, pi]): sent as YAW_ALIGN at the next tick, kept
        inside the frame's open range (|yaw| < pi, a float32 on the chip)."""
        lim = 3.1415  # float32(pi) rounds above pi; the firmware refuses |yaw| >= 3.14159265f
        self.yaw = min(lim, max(-lim, float(yaw)))


def run_sil(
    path: Route,
    timeout: float,
    seed: int = 0,
    sensors: SensorConfig | None = None,
    plant: Any = "nominal",
    gait: GaitParams | None = None,
    firmware: Firmware | None = None,
    imu_packets: tuple[str, ...] = ("angle", "quat"),
    lookahead: float | None = None,
    progress: Any = None,
    events: Any = None,
    faults: Any = None,
    yaw_align: YawAlignParams | None = None,
) -> Run:
    """The closed loop of Fig. 7 with the firmware in place of the gait law (``SilDrive``).

    path: the desired path; timeout [s]; seed: sensor noise (and the prototype's draw); sensors:
    SensorConfig (default: the nominal figures, scaled by the plant's noise_scale); plant: a plant object
    (its dt and terrain are used) or a kind for ``echinus.sim.plants.make_plant`` ("nominal",
    "prototype"); gait: sent to the firmware at the start (default GaitParams()); events: as for
    run_closed_loop; faults: echinus.sim.faults (an IMU outage is refused: the firmware's own failsafe
    answers a silent IMU); yaw_align: the host's yaw alignment (default: defaults.toml's), its estimates
    sent as YAW_ALIGN frames. Returns ``echinus.control.loop.Run``; ``run.extra`` has the telemetry (list of
    dicts, every 5th), the cycles per control update (``update_cycles``) and the ACK of the gait
    parameters, and the YAW_ALIGN frames sent and their ACKs.
    """
    from echinus.control.loop import run_closed_loop
    from echinus.sim.plants import make_plant

    p = make_plant(plant, seed=seed) if isinstance(plant, str) else plant
    if getattr(p, "kind", "") == "mujoco" or not hasattr(p, "_w"):
        raise ConfigError(f"plant = {getattr(p, 'kind', p)!r}: the SIL firmware runs against the echinus "
                          "simulator only (nominal, prototype)")
    spec = p.robot
    sensors = sensors if sensors is not None else SensorConfig().scaled(getattr(p, "noise_scale", 1.0))
    gait = gait if gait is not None else GaitParams()
    fw = firmware if firmware is not None else Firmware()
    try:
        ctl = ClosedLoopController(spec, path, gait, lookahead=lookahead,
                                   yaw_align=yaw_align if yaw_align is not None else YawAlignParams())
        robot = SilRobot(p, fw, None, imu_packets=imu_packets)
        drive = SilDrive(robot, P.gait_params_frame(0, gait, spec))
        run = run_closed_loop(p, ctl, sensors, timeout, seed, progress=progress, events=events, drive=drive,
                              faults=faults)
        robot.send(P.stop_frame(drive.seq))
        cyc = update_cycles(*fw.markers())
    finally:
        if firmware is None:
            fw.close()
    run.extra.update({"plant": "sil", "sil_plant": getattr(p, "kind", "nominal"), "firmware": str(fw.elf),
                      "telemetry": drive.telemetry, "update_cycles": cyc, "faults_seen": [
                          name for bit, name in P.FAULT_NAMES.items() if drive.faults & bit],
                      "gait_ack": [a.status for a in drive.acks if a.type == P.MSG_GAIT],
                      "yaw_align_sent": drive.yaw_sent,
                      "yaw_align_ack": [a.status for a in drive.acks if a.type == P.MSG_YAW_ALIGN]})
    return run


# ------------------------------------------------------------------------------------- on a pty
class PtyRobot:
    """The SIL robot served in real time on a pseudo-terminal, for the host bridge to drive as if it
    were the robot on a USB serial port. ``port`` is the terminal's device name (open it with pyserial);
    the robot's true x, y (+ camera noise) is sent as ``"t,x,y\\n"`` UDP datagrams to ``udp_target`` at
    ``camera_rate`` [Hz] (a motion-capture feed; t the capture time on the robot's clock, the datagram sent
    ``sensors.camera_latency`` later); ``positions`` and ``attitudes`` keep the true state at those times.
    Runs in a thread; use as a context manager. ``speed`` > 1 runs the simulation that much faster than
    the wall clock (0 = as fast as it can); ``initial`` the plant's state at reset (default: at rest at start)."""

    def __init__(self, udp_target: tuple[str, int] | None = None, plant: Any = "nominal", seed: int = 0,
                 sensors: SensorConfig | None = None, camera_rate: float = 30.0, speed: float = 1.0,
                 firmware: Firmware | None = None, start: tuple[float, float] = (0.0, 0.0),
                 initial: dict[str, Any] | None = None) -> None:
        import pty
        import tty

        from echinus.sim.plants import make_plant

        self.plant = make_plant(plant, seed=seed) if isinstance(plant, str) else plant
        self.sensors = sensors if sensors is not None else SensorConfig()
        imu, self.camera = self.sensors.build(seed)
        self.firmware = firmware if firmware is not None else Firmware()
        self.robot = SilRobot(self.plant, self.firmware, imu)
        # initial: plant.reset's state (a gait file's ``initial``); else at rest at ``start``
        self.robot.reset(**(initial if initial is not None else {"position": (*start, self.plant.robot.rest_height())}))
        self.master, self.slave = pty.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self.slave)
        self.udp_target = udp_target
        self.camera_rate = camera_rate
        self.speed = speed
        self.error: BaseException | None = None
        self.bytes_in = 0
        self.bytes_out = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._loop, name="echinus-sil-pty", daemon=True)
        self.positions: list[tuple[float, float, float]] = []  # (t, x, y) [s, m, m] true, at camera_rate
        self.attitudes: list[tuple[float, float, float, float, float]] = []  # (t, w, x, y, z) true, the same times

    def __enter__(self) -> PtyRobot:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=10)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.firmware.close()

    @property
    def time(self) -> float:
        return self.robot.time

    def _loop(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if self.udp_target else None
        chunk = max(1, int(round(0.005 / self.plant.dt)))  # 5 ms of simulation per pass
        wall0 = time.monotonic()
        next_cam = 0.0
        try:
            while not self._stop.is_set():
                try:
                    data = os.read(self.master, 4096)
                except (BlockingIOError, InterruptedError):
                    data = b""
                except OSError:
                    data = b""
                if data:
                    self.bytes_in += len(data)
                    self.firmware.write(0, data)
                with self._lock:
                    self.robot.step(chunk)
                out = self.firmware.read(0)
                if out:
                    self.bytes_out += len(out)
                    try:
                        os.write(self.master, out)
                    except (BlockingIOError, OSError):
                        pass  # nobody reading: the bytes are lost, as on a real line
                t = self.robot.time
                if t >= next_cam:
                    next_cam += 1.0 / self.camera_rate
                    st = self.robot.state
                    pos = st.position
                    self.positions.append((t, float(pos[0]), float(pos[1])))
                    w, x, y, z = (float(c) for c in st.orientation)
                    self.attitudes.append((t, w, x, y, z))
                    if sock is not None and self.udp_target is not None:
                        r = self.camera.read(t, pos)
                        if r is not None:
                            sock.sendto(f"{r.time:.4f},{r.value[0]:.5f},{r.value[1]:.5f}\n".encode(), self.udp_target)
                if self.speed > 0:
                    ahead = t / self.speed - (time.monotonic() - wall0)
                    if ahead > 0:
                        time.sleep(ahead)
        except BaseException as e:  # pragma: no cover - reported to the caller
            self.error = e
        finally:
            if sock is not None:
                sock.close()


def main(argv: list[str] | None = None) -> int:
    """``python -m echinus.hw.sil --udp HOST:PORT [--seed S] [--plant nominal|prototype]``: serve the SIL
    robot on a pseudo-terminal until Ctrl-C, its position fed to HOST:PORT, for ``echinus robot`` to
    drive as if it were the real one (docs/calibration.md walks through it)."""
    import argparse

    from echinus.hw import firmware as fwm

    ap = argparse.ArgumentParser(prog="python -m echinus.hw.sil", description=main.__doc__)
    ap.add_argument("--udp", default="127.0.0.1:5005", help="where to send the position feed (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=0, help="sensor noise (and the prototype's draw)")
    ap.add_argument("--plant", default="nominal", choices=("nominal", "prototype"))
    a = ap.parse_args(argv)
    host, _, port = a.udp.rpartition(":")
    elf, lib = fwm.build()
    with PtyRobot(udp_target=(host or "127.0.0.1", int(port)), plant=a.plant, seed=a.seed,
                  firmware=Firmware(elf, lib)) as robot:
        print(f"SIL robot on {robot.port}; position feed to {a.udp}; Ctrl-C to stop", flush=True)
        try:
            while robot.error is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    if robot.error is not None:
        raise robot.error
    return 0


__all__ = ["PtyRobot", "SilDrive", "SilRobot", "main", "run_sil"]


if __name__ == "__main__":
    raise SystemExit(main())
