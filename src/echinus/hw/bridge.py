"""The host side of a real robot: the tracker (Fig. 6) on the host, fed by an external position source,
sending heading commands to the robot's firmware over the serial protocol (echinus.hw.wire).

    run_robot(port, path, position_source, ...) -> BridgeResult

``port`` is a device name opened with pyserial (``/dev/ttyACM0``, a pseudo-terminal of
``echinus.hw.sil.PtyRobot``) or any object with ``read(n)`` / ``write(bytes)``. The firmware runs the gait law
at its IMU rate by itself; the host only sends the heading (at every position update, and at least every
``keepalive`` seconds) and listens to the telemetry. If positions stop coming for ``stale`` seconds the
host sends STOP (the firmware's own failsafe would stop the legs 1 s after the last frame anyway).

Position sources (plug-ins): anything with ``poll() -> (t, x, y) | None`` (newest sample since the last
call, non-blocking) and ``close()``:
- ``CsvSource``: rows ``t,x,y`` [s, m, m] from a file (replayed in real time, or followed as it grows);
- ``UdpSource``: datagrams ``t,x,y`` (text, one sample each), as motion-capture relays send them;
- ``ArucoSource``: an OpenCV ArUco marker on the robot seen by one overhead camera (``ArucoTracker``
  does the geometry and can be used on single images).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.control.sensors import Reading, SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.hw import wire as P
from echinus.hw.host_yaw import HostYawAlign
from echinus.hw.sources import PositionSource
from echinus.model.robot import RobotSpec


# ------------------------------------------------------------------------------------- the link
def open_port(port: str | os.PathLike[str], baud: int = 115200) -> Any:
    """A pyserial port (8N1, non-blocking reads)."""
    try:
        import serial
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ImportError("the robot bridge needs pyserial: pip install pyserial") from e
    return serial.Serial(os.fspath(port), baudrate=baud, timeout=0, write_timeout=1.0)


class RobotLink:
    """Frames to and from the robot on a serial-like object (``read(n)``, ``write(b)``)."""

    def __init__(self, port: Any) -> None:
        self.port = port
        self.seq = 0
        self.sent = 0
        self.decoder = P.FrameDecoder()
        self.telemetry: P.Telemetry | None = None
        self.acks: list[P.Ack] = []
        self.pongs: list[P.Frame] = []

    def _send(self, make: Any, *args: Any) -> int:
        seq = self.seq
        self.port.write(make(seq, *args))
        self.seq = (seq + 1) & 0xFF
        self.sent += 1
        return seq

    def heading(self, psi: float) -> int:
        return self._send(P.heading_frame, float(psi))

    def gait(self, gait: GaitParams, spec: RobotSpec) -> int:
        return self._send(P.gait_params_frame, gait, spec)

    def stop(self) -> int:
        return self._send(P.stop_frame)

    def legs(self, stream_seq: int, speeds: Any, full_speed: float) -> int:
        """LEGS: every leg's speed [m/s] (protocol 5; echinus.hw.leg_stream streams them)."""
        return self._send(P.legs_frame, stream_seq, speeds, full_speed)

    def yaw_align(self, yaw: float) -> int:
        return self._send(P.yaw_align_frame, float(yaw))

    def ping(self, payload: bytes = b"") -> int:
        return self._send(P.ping_frame, payload)

    def poll(self) -> list[P.Telemetry | P.Ack | P.Frame]:
        data = self.port.read(4096) or b""
        out = [P.decode(f) for f in self.decoder.feed(data)]
        for m in out:
            if isinstance(m, P.Telemetry):
                self.telemetry = m
            elif isinstance(m, P.Ack):
                self.acks.append(m)
            elif m.type == P.MSG_PONG:
                self.pongs.append(m)
        return out

    def wait_ack(self, seq: int, timeout: float = 1.0, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> P.Ack | None:
        end = clock() + timeout
        while clock() < end:
            self.poll()
            for a in self.acks:
                if a.seq == seq:
                    return a
            sleep(0.005)
        return None


def robot_version(link: RobotLink, timeout: float = 1.0, tries: int = 3,
                  clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> int:
    """The robot's protocol version (PING "echinus", its PONG, docs/protocol.md "Version negotiation");
    TimeoutError if it never answers; a robot of protocol 1-2 raises P.ProtocolVersionError at its first
    TELEMETRY."""
    for _ in range(tries):
        seq = link.ping(b"echinus")
        end = clock() + timeout
        while clock() < end:
            link.poll()
            for f in link.pongs:
                if f.seq == seq:
                    return P.pong_version(f, b"echinus")
            sleep(0.005)
    raise TimeoutError(f"the robot did not answer PING ({tries} tries, {timeout:g} s each)")


def require_protocol(link: RobotLink, need: int = P.PROTOCOL_VERSION, what: str = "",
                     clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> int:
    """The robot's protocol version, or P.ProtocolVersionError (what each side speaks, what to do) if it is
    older than ``need``."""
    version = robot_version(link, clock=clock, sleep=sleep)
    if version < need:
        raise P.version_mismatch(str(version) if version >= 5 else "4 or older (its PONG has no version byte)",
                                 need, what)
    return version


@dataclass
class BridgeResult:
    """What a robot run recorded: per position sample its arrival time [s, ``clock`` since start], position
    (x, y) [m], the heading sent [rad] and the source's own timestamp ``source_time`` [s, the source's
    clock]; telemetry (one dict per received frame, every ``telemetry_every``-th, with ``host_time`` [s,
    ``clock`` since start] when it was read); outcome "reached" / "timeout" / "interrupted"; tracker
    progress [m]; the gait ACK status; ``clock_start``. ``echinus.hw.runlog.write_robot_run`` writes it as
    a run folder."""

    time: NDArray[np.float64]
    position: NDArray[np.float64]
    heading: NDArray[np.float64]
    telemetry: list[dict[str, Any]]
    outcome: str
    progress: float
    gait_ack: int | None
    frames_sent: int
    bad_frames: int
    source_time: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    clock_start: float = 0.0  # [s] ``clock()`` when the run started (its times are since then)
    commands: NDArray[np.float64] | None = None  # (K, N) [m/s] the LEGS speeds sent (hw.leg_stream), one per tick
    yaw_align_sent: list[float] = field(default_factory=list)  # [rad] every YAW_ALIGN sent, in order
    yaw_align_ack: list[int] = field(default_factory=list)  # their ACK statuses


def run_robot(
    port: Any,
    path: Route,
    position_source: PositionSource,
    gait: GaitParams | None = None,
    spec: RobotSpec | None = None,
    timeout: float = 600.0,
    baud: int = 115200,
    lookahead: float | None = None,
    stale: float = 0.5,
    keepalive: float = 0.25,
    telemetry_every: int = 1,
    on_update: Any = None,
    clock: Callable[[], float] = time.monotonic,
    yaw_align: YawAlignParams | None = None,
    camera_latency: float | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> BridgeResult:
    """Drive the real robot (or a PtyRobot) along ``path`` with positions from ``position_source``.

    port: device name or serial-like object; gait: sent first (GAIT frame, must be ACKed OK; default
    GaitParams()); spec: the robot (default RobotSpec.paper12()); timeout [s] wall clock; stale [s]:
    no position this long -> STOP until positions return; keepalive [s]: the heading is re-sent at least
    this often; on_update(t, xy, heading, telemetry) is called at every position sample. clock [s]: the
    clock of timeout, stale, keepalive, ACK waits and the recorded times, and sleep(s) its wait between
    polls: a simulated robot's time and a sleep that advances it run the bridge in lock step with the
    SIL robot, with no wall-clock read at all (the same run, bit for bit, however loaded the host is).
    yaw_align (default: defaults.toml's [yaw_align]): the IMU-to-camera yaw estimator run on the telemetry's
    attitude and the position fixes (hw.host_yaw), each new estimate sent as YAW_ALIGN; camera_latency [s]
    (default: defaults.toml's [sensors]): the source's delay from capture to arrival, for it.
    Always sends STOP at the end (also on Ctrl-C / errors).
    """
    spec = spec if spec is not None else RobotSpec.paper12()
    gait = gait if gait is not None else GaitParams()
    ser = open_port(port, baud) if isinstance(port, (str, os.PathLike)) else port
    link = RobotLink(ser)
    ctl = ClosedLoopController(spec, path, gait, lookahead=lookahead)
    ctl.reset()
    align = HostYawAlign(yaw_align if yaw_align is not None else YawAlignParams(), spec,
                         SensorConfig().camera_latency if camera_latency is None else camera_latency)
    times: list[float] = []
    src_t: list[float] = []
    pos: list[tuple[float, float]] = []
    heads: list[float] = []
    tel: list[dict[str, Any]] = []
    outcome = "timeout"
    ack_status: int | None = None
    n_tel = 0
    t0 = clock()
    try:
        require_protocol(link, P.PROTOCOL_VERSION, "the host's 100 Hz telemetry and its GAIT", clock, sleep)
        ack = None
        for _ in range(3):
            ack = link.wait_ack(link.gait(gait, spec), timeout=1.0, clock=clock, sleep=sleep)
            if ack is not None:
                break
        if ack is None:
            raise TimeoutError("the robot did not answer the GAIT frame (3 tries, 1 s each)")
        ack_status = ack.status
        if not ack.ok:
            raise ValueError(f"the robot refused the gait parameters: {P.ACK_NAMES.get(ack.status, ack.status)}")
        t0 = clock()
        last_pos: float | None = None
        last_sent = -1e9
        stopped = True
        while True:
            now = clock() - t0
            if now > timeout:
                break
            sample = position_source.poll()
            if sample is not None:
                t_s, x, y = sample
                last_pos = now
                xy = np.array([x, y])
                ctl.on_camera(Reading(t_s, xy, now))
                times.append(clock() - t0)  # it arrived by now (the run log relates the clocks with this)
                src_t.append(float(t_s))
                pos.append((x, y))
                heads.append(ctl.heading)
                yaw = align.fix(xy, times[-1])
                if yaw is not None:
                    link.yaw_align(yaw)
                if on_update is not None:
                    on_update(now, xy, ctl.heading, link.telemetry)
                if ctl.done:
                    outcome = "reached"
                    break
                link.heading(ctl.heading)
                last_sent, stopped = now, False
            elif last_pos is not None and not stopped and now - last_pos > stale:
                link.stop()
                stopped = True
            elif not stopped and now - last_sent > keepalive:
                link.heading(ctl.heading)
                last_sent = now
            got = link.poll()
            read_at = clock() - t0  # when these frames were read (the run log's clock relation)
            for m in got:
                if isinstance(m, P.Telemetry):
                    align.telemetry(m, read_at)
                    if n_tel % telemetry_every == 0:
                        d = m.to_dict()
                        d["host_time"] = read_at
                        tel.append(d)
                    n_tel += 1
            sleep(0.002)
    except KeyboardInterrupt:
        outcome = "interrupted"
    finally:
        try:
            link.stop()
        except Exception:  # pragma: no cover - the port may be gone
            pass
    return BridgeResult(np.asarray(times), np.asarray(pos).reshape(-1, 2), np.asarray(heads), tel, outcome,
                        float(ctl.tracker.progress), ack_status, link.sent, link.decoder.bad,
                        np.asarray(src_t), float(t0), yaw_align_sent=list(align.sent),
                        yaw_align_ack=[a.status for a in link.acks if a.type == P.MSG_YAW_ALIGN])


__all__ = ["BridgeResult", "RobotLink", "open_port", "run_robot"]
