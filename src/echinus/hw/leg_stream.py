"""Host-driven legs: the LEGS frame stream (protocol 5, docs/protocol.md) from a controller on the host.

A *leg controller* is any callable ``controller(state: StreamState) -> speeds | None``: given the host's
time, the newest telemetry and the newest position fix, it returns every leg's speed [m/s] for the next
tick (None: done). ``GaitPlayer`` plays an open-loop gait file this way (the paper's Fig. 10 on the robot);
``hw.host_controller.HostController`` runs the tracker and the learned policy (or the law) on the host.

- ``run_legs(port, controller, ...)``: the bridge's loop for a real robot (or a ``PtyRobot``): checks the
  robot's protocol (PING/PONG: 5 or newer), sends STOP (a fresh stream), then one LEGS frame per tick at
  ``rate``, its stream_seq counting up; records telemetry and position fixes like ``run_robot``.
- ``replay_sil(gait, plant, ...)``: the same frames sent to the SIL firmware in process, deterministic:
  what ``echinus replay --plant sil`` runs.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.gaitfile import GaitFile
from echinus.control.loop import Run
from echinus.hw import wire as P
from echinus.hw.bridge import BridgeResult, RobotLink, open_port, require_protocol, robot_version
from echinus.hw.sources import PositionSource
from echinus.model.robot import RobotSpec
from echinus.util.validation import ConfigError


@dataclass(frozen=True)
class StreamState:
    """What a leg controller sees at tick ``tick``: ``time`` [s] on the bridge's clock since the stream
    started, the newest telemetry (None before the first) and the newest position fix (t, x, y) or None."""

    tick: int
    time: float
    telemetry: P.Telemetry | None
    position: tuple[float, float, float] | None


LegController = Callable[[StreamState], "NDArray[np.float64] | None"]


@dataclass
class GaitPlayer:
    """A gait file as a leg controller: the commands of the tick that ``state.time`` falls in (each held
    for the gait's tick period), None after the last."""

    gait: GaitFile

    def __call__(self, state: StreamState) -> NDArray[np.float64] | None:
        k = int(np.floor(state.time / self.gait.tick_period + 1e-9))
        return self.gait.commands[k] if k < self.gait.ticks else None


def run_legs(
    port: Any,
    controller: LegController,
    spec: RobotSpec | None = None,
    rate: float = 100.0,
    timeout: float = 600.0,
    position_source: PositionSource | None = None,
    baud: int = 115200,
    clock: Callable[[], float] = time.monotonic,
    telemetry_every: int = 1,
) -> BridgeResult:
    """Stream ``controller``'s leg speeds to the robot as LEGS frames, one every 1/``rate`` s of ``clock``
    (at most 100 Hz: the law's rate, the budget of docs/protocol.md), until it returns None ("done") or
    ``timeout`` [s]. A robot older than protocol 5 is refused with a clear error before anything moves.
    Sends STOP first (a fresh stream) and at the end (also on Ctrl-C / errors). Position fixes, if a source
    is given, are recorded (not used unless the controller reads them). BridgeResult.heading is nan (no
    HEADING is sent); ``commands`` holds the speeds sent, one row per frame (a host that falls behind skips
    the ticks it missed: stream_seq is the tick number)."""
    spec = spec if spec is not None else RobotSpec.paper12()
    if not 0 < rate <= 100.0:
        raise ConfigError(f"rate = {rate!r} Hz: allowed (0, 100] (the law's rate; docs/protocol.md byte budget)")
    ser = open_port(port, baud) if isinstance(port, (str, os.PathLike)) else port
    link = RobotLink(ser)
    times: list[float] = []
    src_t: list[float] = []
    pos: list[tuple[float, float]] = []
    tel: list[dict[str, Any]] = []
    cmds: list[NDArray[np.float64]] = []
    outcome = "timeout"
    n_tel = 0
    fix: tuple[float, float, float] | None = None
    t0 = clock()
    try:
        require_protocol(link, 5, "streaming leg commands needs LEGS, protocol 5")
        ack = link.wait_ack(link.stop(), timeout=1.0)
        if ack is None or not ack.ok:
            raise TimeoutError("the robot did not acknowledge STOP before the stream")
        t0 = clock()
        tick = 0
        while True:
            now = clock() - t0
            if now > timeout:
                break
            if position_source is not None:
                sample = position_source.poll()
                if sample is not None:
                    fix = (float(sample[0]), float(sample[1]), float(sample[2]))
                    times.append(clock() - t0)
                    src_t.append(fix[0])
                    pos.append((fix[1], fix[2]))
            if now >= tick / rate:
                u = controller(StreamState(tick, now, link.telemetry, fix))
                if u is None:  # done; a controller may say how (HostController: "reached")
                    outcome = str(getattr(controller, "outcome", None) or "done")
                    break
                u = np.asarray(u, dtype=np.float64)
                link.legs(tick & 0xFFFF, u, spec.leg_speed)
                cmds.append(u)
                # the next tick due; a late host skips the ticks it missed rather than sending them in a
                # burst (the robot's 128-byte receive ring holds under four LEGS frames)
                tick = max(tick + 1, int(np.floor(now * rate + 1e-9)) + 1)
            got = link.poll()
            read_at = clock() - t0
            for m in got:
                if isinstance(m, P.Telemetry):
                    if n_tel % telemetry_every == 0:
                        d = m.to_dict()
                        d["host_time"] = read_at
                        tel.append(d)
                    n_tel += 1
            time.sleep(0.001)
    except KeyboardInterrupt:
        outcome = "interrupted"
    finally:
        try:
            link.stop()
        except Exception:  # pragma: no cover - the port may be gone
            pass
    return BridgeResult(np.asarray(times), np.asarray(pos).reshape(-1, 2), np.full(len(times), np.nan), tel,
                        outcome, 0.0, None, link.sent, link.decoder.bad, np.asarray(src_t), float(t0),
                        commands=np.asarray(cmds).reshape(-1, spec.n_legs))


def replay_sil(gait: GaitFile, plant: Any, sensors: Any = None, seed: int = 0, firmware: Any = None,
               initial: dict[str, Any] | None = None) -> Run:
    """``replay_gait`` through the firmware: the SIL robot (``hw.sil.SilRobot``: plant + firmware on simavr +
    IMU) gets one LEGS frame at the start of every gait tick and runs the tick; the pins are the legs.
    Deterministic. ``run.extra`` has the telemetry (every 5th frame), the cycles per control update and the
    faults seen."""
    from echinus.control.sensors import SensorConfig
    from echinus.hw.firmware import Firmware, update_cycles
    from echinus.hw.sil import SilRobot

    steps = int(round(gait.tick_period / plant.dt))
    if steps < 1 or abs(steps * plant.dt - gait.tick_period) > 1e-9:
        raise ConfigError(f"gait tick_period = {gait.tick_period:g} s is not a whole number of plant steps "
                          f"(dt = {plant.dt:g} s)")
    sensors = sensors if sensors is not None else SensorConfig()
    imu, _ = sensors.build(seed)
    fw = firmware if firmware is not None else Firmware()
    init = dict(gait.initial if initial is None else initial)
    spec = plant.robot
    rows: list[Any] = []
    tel: list[dict[str, Any]] = []
    faults = 0
    try:
        robot = SilRobot(plant, fw, imu)
        robot.reset(**init)
        for k, u in enumerate(gait.commands):
            robot.send(P.legs_frame(k & 0xFF, k & 0xFFFF, u, spec.leg_speed))
            robot.step(steps)
            rows.append(robot.state)
            for m in robot.receive():
                if isinstance(m, P.Telemetry):
                    faults |= m.faults if k > 2 else 0
                    if m.seq % 5 == 0:
                        tel.append(m.to_dict())
        robot.send(P.stop_frame(gait.ticks & 0xFF))
        cyc = update_cycles(*fw.markers())
    finally:
        if firmware is None:
            fw.close()
    k = gait.ticks
    run = Run(time=np.array([s.time for s in rows]), position=np.array([s.position for s in rows]),
              orientation=np.array([s.orientation for s in rows]), leg_lengths=np.array([s.leg_lengths for s in rows]),
              commands=gait.commands.copy(), heading=np.full(k, np.nan), imu=np.full((k, 4), np.nan),
              camera=np.full((k, 2), np.nan), outcome="open-loop", initial=init, tick_period=gait.tick_period)
    run.extra.update({"plant": "sil", "firmware": str(fw.elf), "telemetry": tel, "update_cycles": cyc,
                      "faults_seen": [name for bit, name in P.FAULT_NAMES.items() if faults & bit]})
    return run


__all__ = ["GaitPlayer", "LegController", "StreamState", "replay_sil", "robot_version", "run_legs"]
