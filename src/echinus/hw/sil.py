"""Software in the loop: the robot's real firmware (firmware/, an atmega2560 ELF) run on simavr against
the echinus simulator (docs/firmware.md).

The chain is the prototype's (paper Sec. 2.2, Fig. 3) with the hardware replaced by simulations:

    simulator attitude --Imu (noise, drift)--> WitMotion 0x53 + 0x59 packets --UART1--> firmware
    simulator x, y --Camera--> Tracker (Fig. 6) --HEADING frames (echinus.hw.wire)--UART0--> firmware
    firmware: gait law (cpp/include/echinus/gait.hpp, float) --> PWM + direction pins (firmware/src/pins.h)
    harness (firmware/sil/harness.c) reads the pins back --> leg speeds = duty * leg_speed --> simulator

The harness is a C shared library over libsimavr (the instruction loop stays in C) loaded with ctypes.
``run_sil`` is the closed loop of ``echinus.control.loop.run_closed_loop`` with the gait law replaced by the
firmware; it returns the same ``Run`` record. ``PtyRobot`` serves the firmware's host UART on a
pseudo-terminal in real time (for the bridge, echinus.hw.bridge, to talk to as if it were the robot).
"""

from __future__ import annotations

import math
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
from echinus.hw import wire as P
from echinus.hw import wit as W
from echinus.hw.firmware import Firmware, update_cycles
from echinus.model.robot import RobotSpec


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
        self._cpstep = int(round(self.plant.dt * self.firmware.frequency))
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
) -> Run:
    """The closed loop of Fig. 7 with the firmware in place of the gait law: tracker on the host side
    (HEADING frames at every camera frame), IMU packets at the IMU rate, leg speeds from the pins.

    path: the desired path; timeout [s]; seed: sensor noise (and the prototype's draw); sensors:
    SensorConfig (default: the nominal figures, scaled by the plant's noise_scale); plant: a plant object
    or a kind for ``echinus.sim.plants.make_plant`` ("nominal", "prototype"); gait: sent to the firmware at
    the start (default GaitParams()). Returns ``echinus.control.loop.Run``; ``run.extra`` has the telemetry
    (list of dicts, every 5th), the cycles per control update (``update_cycles``) and the ACK of the
    gait parameters.
    """
    from echinus.sim.plants import make_plant

    p = make_plant(plant, seed=seed) if isinstance(plant, str) else plant
    spec = p.robot
    sensors = sensors if sensors is not None else SensorConfig().scaled(getattr(p, "noise_scale", 1.0))
    gait = gait if gait is not None else GaitParams()
    fw = firmware if firmware is not None else Firmware()
    imu, camera = sensors.build(seed)
    tick = 1.0 / sensors.imu_rate
    steps = int(round(tick / p.dt))
    if steps < 1 or abs(steps * p.dt - tick) > 1e-9:
        raise ValueError(f"imu_rate = {sensors.imu_rate:g} Hz: its period must be a whole number of plant steps")
    ctl = ClosedLoopController(spec, path, gait, lookahead=lookahead)
    robot = SilRobot(p, fw, imu, imu_packets=imu_packets)
    init = {"position": (*path.start, spec.rest_height())}
    robot.reset(**init)
    ctl.reset()
    seq = 0

    def send(frame: bytes) -> None:
        nonlocal seq
        robot.send(frame)
        seq = (seq + 1) & 0xFF

    gait_frame = P.gait_params_frame(seq, gait, spec)
    seq += 1  # sent once the chip has booted (after the first tick), as a host does after opening the port
    n_max = int(math.ceil(timeout / tick))
    n = spec.n_legs
    rec: dict[str, NDArray[np.float64]] = {
        "time": np.empty(n_max), "position": np.empty((n_max, 3)), "orientation": np.empty((n_max, 4)),
        "leg_lengths": np.empty((n_max, n)), "commands": np.empty((n_max, n)), "heading": np.empty(n_max),
        "imu": np.full((n_max, 4), np.nan), "camera": np.full((n_max, 2), np.nan)}
    telemetry: list[dict[str, Any]] = []
    acks: list[P.Ack] = []
    faults_seen = 0
    outcome = "timeout"
    z_fell = 0.5 * spec.leg_length_min
    k = 0
    while k < n_max:
        t = robot.time
        st = robot.state
        frame = camera.read(t, st.position)
        if frame is not None:
            rec["camera"][k] = frame.value
            ctl.on_camera(frame)
            if not ctl.done:
                send(P.heading_frame(seq, ctl.heading))
        if ctl.done:
            outcome = "reached"
            break
        if k == 1:
            robot.send(gait_frame)
        u = robot.step(steps)
        s2 = robot.state
        rec["time"][k], rec["position"][k], rec["orientation"][k] = robot.time, s2.position, s2.orientation
        rec["leg_lengths"][k], rec["commands"][k], rec["heading"][k] = s2.leg_lengths, u, ctl.heading
        if robot.last_imu is not None:
            rec["imu"][k] = robot.last_imu
        for m in robot.receive():
            if isinstance(m, P.Telemetry):
                faults_seen |= m.faults if k > 20 else 0
                if m.seq % 5 == 0:
                    telemetry.append(m.to_dict())
            elif isinstance(m, P.Ack):
                acks.append(m)
        k += 1
        if progress is not None:
            progress.update(tick)
        if rec["position"][k - 1, 2] < z_fell:
            outcome = "fell"
            break
    robot.send(P.stop_frame(seq))
    r = {key: a[:k] for key, a in rec.items()}
    cyc = update_cycles(*fw.markers())
    extra = {"plant": "sil", "sil_plant": getattr(p, "kind", "nominal"), "firmware": str(fw.elf),
             "telemetry": telemetry, "update_cycles": cyc, "faults_seen": [
                 name for bit, name in P.FAULT_NAMES.items() if faults_seen & bit],
             "gait_ack": [a.status for a in acks if a.type == P.MSG_GAIT]}
    if firmware is None:
        fw.close()
    return Run(r["time"], r["position"], r["orientation"], r["leg_lengths"], r["commands"], r["heading"], r["imu"],
               r["camera"], outcome=outcome, initial=init, tick_period=tick,
               progress=float(ctl.tracker.progress), extra=extra)


# ------------------------------------------------------------------------------------- on a pty
class PtyRobot:
    """The SIL robot served in real time on a pseudo-terminal, for the host bridge to drive as if it
    were the robot on a USB serial port. ``port`` is the terminal's device name (open it with pyserial);
    the robot's true x, y (+ camera noise) is sent as ``"t,x,y\\n"`` UDP datagrams to ``udp_target`` at
    ``camera_rate`` [Hz] (a motion-capture feed). Runs in a thread; use as a context manager.
    ``speed`` > 1 runs the simulation that much faster than the wall clock (0 = as fast as it can)."""

    def __init__(self, udp_target: tuple[str, int] | None = None, plant: Any = "nominal", seed: int = 0,
                 sensors: SensorConfig | None = None, camera_rate: float = 30.0, speed: float = 1.0,
                 firmware: Firmware | None = None, start: tuple[float, float] = (0.0, 0.0)) -> None:
        import pty
        import tty

        from echinus.sim.plants import make_plant

        self.plant = make_plant(plant, seed=seed) if isinstance(plant, str) else plant
        self.sensors = sensors if sensors is not None else SensorConfig()
        imu, self.camera = self.sensors.build(seed)
        self.firmware = firmware if firmware is not None else Firmware()
        self.robot = SilRobot(self.plant, self.firmware, imu)
        self.robot.reset(position=(*start, self.plant.robot.rest_height()))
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
        self.positions: list[tuple[float, float, float]] = []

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
                    pos = self.robot.state.position
                    self.positions.append((t, float(pos[0]), float(pos[1])))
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


__all__ = ["PtyRobot", "SilRobot", "run_sil"]
