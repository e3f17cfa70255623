"""The framed serial link between host and robot (host side; the WitMotion IMU stream is echinus.hw.wit).

Host link (docs/protocol.md; the firmware side is firmware/src/link.h):

    0xA5 0x5A | type u8 | seq u8 | len u8 (0..64) | payload[len] | crc16 u16 (little-endian)

``crc16`` is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection) over type, seq, len and
payload. All fields are little-endian; floats are IEEE-754 binary32. The host numbers its frames with
``seq`` (mod 256); the robot's replies (ACK, PONG) carry the seq of the frame they answer and its
telemetry carries its own counter. tests/vectors/protocol.json holds byte-exact frames that both the
Python and the firmware side are tested against.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import defaults as D
from echinus.util.validation import ConfigError

SYNC = b"\xa5\x5a"
MAX_PAYLOAD = 64
OVERHEAD = 7  # sync 2 + header 3 + crc 2

# The GAIT layout and the protocol version: [wire] of echinus/data/defaults.toml (the firmware's copy,
# firmware/src/gait_wire.h, is generated from it by tools/gen_defaults.py).
PROTOCOL_VERSION: int = D.WIRE["version"]
GAIT_FIELDS: tuple[str, ...] = D.WIRE["gait_fields"]  # alpha, beta [rad], speed [m/s], ..., still_distance [h]
GAIT_LEN = 4 * len(GAIT_FIELDS) + 1
_GAIT = struct.Struct(f"<{len(GAIT_FIELDS)}fB")

# host -> robot
MSG_HEADING = 0x01  # f32 heading [rad]
MSG_GAIT = 0x02  # f32 per GAIT_FIELDS, then u8 law (GAIT_LEN bytes)
MSG_STOP = 0x03  # no payload -> ACK
MSG_PING = 0x04  # any payload (<= 32 bytes) -> PONG
MSG_YAW_ALIGN = 0x05  # f32 the IMU's yaw misalignment [rad], |.| < pi -> ACK
MSG_LEGS = 0x06  # u16 stream seq, N_LEGS x i16 leg speed / full-duty speed (Q15); no reply

# robot -> host
MSG_TELEMETRY = 0x81
MSG_ACK = 0x82  # u8 type, u8 status
MSG_PONG = 0x84  # the PING's payload, then (protocol >= 5) u8 protocol version

ACK_OK, ACK_BAD_VALUE, ACK_BAD_LENGTH, ACK_UNKNOWN_TYPE = 0, 1, 2, 3
ACK_NAMES = {0: "ok", 1: "bad value", 2: "bad length", 3: "unknown type"}

FAULT_IMU_SILENT = 0x0001
FAULT_HOST_SILENT = 0x0002
FAULT_RX_OVERFLOW = 0x0004
FAULT_RESET_WDT = 0x0008
FAULT_LEGS_SILENT = 0x0010  # the LEGS stream stopped for > LEGS_TIMEOUT: legs stopped
FAULT_NAMES = {FAULT_IMU_SILENT: "imu_silent", FAULT_HOST_SILENT: "host_silent",
               FAULT_RX_OVERFLOW: "rx_overflow", FAULT_RESET_WDT: "reset_by_watchdog",
               FAULT_LEGS_SILENT: "legs_silent"}

MODE_IDLE, MODE_RUN, MODE_FAILSAFE, MODE_LEGS = 0, 1, 2, 3
MODE_NAMES = {0: "idle", 1: "run", 2: "failsafe", 3: "legs"}
MODE_NAMES_INV = {name: code for code, name in MODE_NAMES.items()}

TELEMETRY_LEN = 54  # while the robot holds a LEGS stream; TELEMETRY_LEN_BASE (protocol 4's layout) otherwise
TELEMETRY_LEN_BASE = 50
# TELEMETRY payload lengths of older firmware -> the protocols that sent them (docs/protocol.md's table)
TELEMETRY_LEN_OLD = {48: "1-2"}
N_LEGS = 12
LEG_UNKNOWN = 255  # telemetry leg length: not known yet
LEGS_LEN = 2 + 2 * N_LEGS  # LEGS payload
LEGS_TIMEOUT = 0.2  # [s] the firmware's ECHINUS_LEGS_TIMEOUT_MS: mode legs stops when the stream pauses this long


class ProtocolError(ValueError):
    """A message that cannot be encoded or decoded (bad length, value out of range)."""


class ProtocolVersionError(ProtocolError, ConfigError):
    """The robot speaks another protocol version than this host (docs/protocol.md "Version negotiation");
    a ConfigError too, so that the CLI prints it as a plain error."""


def version_mismatch(robot: str, need: int = PROTOCOL_VERSION, what: str = "") -> ProtocolVersionError:
    """The error for a robot of protocol ``robot`` (a version or a range) where this host needs ``need``:
    what each side speaks and what to do."""
    why = f" ({what})" if what else ""
    return ProtocolVersionError(
        f"the robot speaks protocol {robot}, this host protocol {PROTOCOL_VERSION}{why}: flash the firmware "
        f"of this echinus release (make -C firmware flash PORT=..., docs/robot.md step 1); a robot of "
        f"protocol >= {need} is needed")


def crc16(data: bytes | bytearray | Iterable[int], crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (check value: crc16(b"123456789") == 0x29B1)."""
    for b in bytes(data):
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


@dataclass(frozen=True)
class Frame:
    """One decoded frame: message ``type``, sequence number ``seq`` and raw ``payload``."""

    type: int
    seq: int
    payload: bytes


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """The bytes of one frame (type and seq in 0..255, payload <= 64 bytes)."""
    if not 0 <= msg_type <= 255 or not 0 <= seq <= 255:
        raise ProtocolError(f"type = {msg_type}, seq = {seq}: both must be in 0..255")
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes: at most {MAX_PAYLOAD}")
    body = bytes((msg_type, seq, len(payload))) + bytes(payload)
    return SYNC + body + struct.pack("<H", crc16(body))


@dataclass
class FrameDecoder:
    """Incremental frame parser: ``feed(bytes) -> [Frame]``. Garbage and bad frames are dropped one
    byte at a time and the held bytes rescanned, exactly like the firmware (firmware/src/link.cpp), so a
    good frame that starts inside a corrupt one is still found. Counters: good, bad, garbage."""

    good: int = 0
    bad: int = 0
    garbage: int = 0
    _buf: bytearray = field(default_factory=bytearray, repr=False)

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        if not isinstance(data, bytes | bytearray | memoryview):  # bytes(5) would be five zero bytes
            raise TypeError(f"feed(data): data must be bytes, not {type(data).__name__}")
        out: list[Frame] = []
        for b in bytes(data):
            self._buf.append(b)
            out.extend(self._scan())
        return out

    def _scan(self) -> list[Frame]:
        out = []
        buf = self._buf
        while buf:
            if buf[0] != SYNC[0] or (len(buf) >= 2 and buf[1] != SYNC[1]):
                self.garbage += 1
                del buf[0]
                continue
            if len(buf) < 5:
                break
            n = buf[4]
            if n > MAX_PAYLOAD:
                self.bad += 1
                del buf[0]
                continue
            total = OVERHEAD + n
            if len(buf) < total:
                break
            if crc16(buf[2:5 + n]) != buf[5 + n] | (buf[6 + n] << 8):
                self.bad += 1
                del buf[0]
                continue
            self.good += 1
            out.append(Frame(buf[2], buf[3], bytes(buf[5:5 + n])))
            del buf[:total]
        return out


# ------------------------------------------------------------------------------------- host messages
def heading_frame(seq: int, heading: float) -> bytes:
    """HEADING: the travel direction psi [rad] (world x towards y)."""
    if not math.isfinite(heading):
        raise ProtocolError(f"heading = {heading!r} must be finite")
    return encode_frame(MSG_HEADING, seq, struct.pack("<f", heading))


def gait_frame(seq: int, alpha: float, beta: float, speed: float, law: str | int = D.GAIT["law"],
               stall_time: float = D.GAIT["stall_time"], kick_duration: float = D.GAIT["kick_duration"],
               kick_angle: float = math.radians(D.GAIT["kick_angle_deg"]), drift_gain: float = D.GAIT["drift_gain"],
               steer_max: float = math.radians(D.GAIT["steer_max_deg"]),
               still_distance: float = D.GAIT["still_distance"], dead_stalls: int = D.GAIT["dead_stalls"],
               escape_kicks: int = D.GAIT["escape_kicks"], escape_gain: float = D.GAIT["escape_gain"],
               escape_angle: float = math.radians(D.GAIT["escape_angle_deg"]),
               escape_duration: float = D.GAIT["escape_duration"], escape_retract: float = D.GAIT["escape_retract"],
               ) -> bytes:
    """GAIT: every parameter of the law: alpha, beta [rad], leg speed [m/s], the omni law's stall_time,
    kick_duration [s], kick_angle [rad], drift_gain [rad per centre height], steer_max [rad] and
    still_distance [centre heights], dead_stalls (an integer 0..255, sent as f32), the escape's
    escape_kicks (an integer 0..255, sent as f32), escape_gain [centre heights], escape_angle [rad],
    escape_duration, escape_retract [s], law ("paper" = 0 or "omni" = 1); defaults:
    echinus/data/defaults.toml.
    The robot checks them (gait::params_valid and the [wire] limits of defaults.toml: 0.01 v_full <= speed
    <= v_full, times < 7.9 s, kick_angle < pi, escape_angle <= pi, drift_gain <= 1, still_distance <= 2,
    escape_gain <= 4) and answers with an ACK; rejected values change nothing."""
    args = locals()  # every field of the frame is an argument of the same name
    vals = {k: args[k] for k in GAIT_FIELDS}
    code = {"paper": 0, "omni": 1}.get(law, -1) if isinstance(law, str) else int(law)
    if code not in (0, 1):
        raise ProtocolError(f"law = {law!r}: allowed 'paper', 'omni' (0, 1)")
    for key in ("dead_stalls", "escape_kicks"):
        n = vals[key]
        if isinstance(n, bool) or not float(n).is_integer() or not 0 <= n <= 255:
            raise ProtocolError(f"{key} = {n!r} must be an integer in [0, 255]")
    for key, x in vals.items():
        if not math.isfinite(x):  # a NaN would be encoded as-is and fail the robot's checks silently
            raise ProtocolError(f"{key} = {x!r} must be finite")
    return encode_frame(MSG_GAIT, seq, _GAIT.pack(*(vals[k] for k in GAIT_FIELDS), code))


def gait_params_frame(seq: int, gait: Any, spec: Any) -> bytes:
    """GAIT from an ``echinus.control.gait.GaitParams`` for a ``RobotSpec``: every field of the law. The
    traverse (traverse_grade_deg > 0) is host-only: the frame does not carry it, so it is refused here
    rather than silently dropped."""
    if getattr(gait, "traverse_grade_deg", 0.0) > 0.0:
        raise ProtocolError(f"traverse_grade_deg = {gait.traverse_grade_deg!r}: the robot's law runs without the "
                            "traverse (the GAIT frame does not carry it; docs/gait.md \"Traverse\"); set it to 0")
    return gait_frame(seq, gait.alpha, gait.beta, gait.speed(spec), gait.law, gait.stall_time, gait.kick_duration,
                      math.radians(gait.kick_angle_deg), gait.drift_gain, math.radians(gait.steer_max_deg),
                      gait.still_distance, gait.dead_stalls, gait.escape_kicks, gait.escape_gain,
                      math.radians(gait.escape_angle_deg), gait.escape_duration, gait.escape_retract)


def yaw_align_frame(seq: int, yaw: float) -> bytes:
    """YAW_ALIGN: the IMU's yaw misalignment [rad], |yaw| < pi: the IMU reads q_z(yaw) (x) q_true
    (echinus.sim.faults.YawMisalignment(yaw)); the robot adds it to every heading, so that the law sees
    the true geometry, and answers with an ACK. Kept until the next YAW_ALIGN (reset: 0)."""
    if not (math.isfinite(yaw) and abs(yaw) < math.pi):
        raise ProtocolError(f"yaw = {yaw!r} must be finite and within (-pi, pi) rad")
    return encode_frame(MSG_YAW_ALIGN, seq, struct.pack("<f", yaw))


def legs_frame(seq: int, stream_seq: int, speeds: Any, full_speed: float) -> bytes:
    """LEGS: every leg's speed [m/s] (+ = extend), |speed| <= ``full_speed`` (the robot's full-duty
    ``RobotSpec.leg_speed``), sent as i16 Q15 fractions of it; ``stream_seq`` (0..65535, wrapping) numbers
    the stream: the robot drops a frame whose stream_seq is not newer (a signed 16-bit difference) than
    the last it took. The robot follows the stream (mode legs, no law) until STOP or a HEADING, and stops
    the legs when it pauses for LEGS_TIMEOUT. No reply: telemetry's legs_seq acknowledges it."""
    u = np.asarray(speeds, dtype=np.float64)
    if u.shape != (N_LEGS,):
        raise ProtocolError(f"LEGS carries {N_LEGS} leg speeds, got shape {u.shape}")
    if not (math.isfinite(full_speed) and full_speed > 0):
        raise ProtocolError(f"full_speed = {full_speed!r} must be finite and > 0 m/s")
    if not np.all(np.isfinite(u)) or np.max(np.abs(u)) > full_speed * (1 + 1e-9):
        raise ProtocolError(f"leg speeds must be finite and within +-{full_speed:g} m/s (the full-duty speed); "
                            f"got max |speed| {np.max(np.abs(u)):g}")
    if not 0 <= stream_seq <= 0xFFFF:
        raise ProtocolError(f"stream_seq = {stream_seq} must be in 0..65535")
    q = np.clip(np.round(u / full_speed * 32767.0), -32767, 32767).astype(int)
    return encode_frame(MSG_LEGS, seq, struct.pack(f"<H{N_LEGS}h", stream_seq, *q.tolist()))


def legs_speeds(payload: bytes, full_speed: float) -> tuple[int, NDArray[np.float64]]:
    """(stream_seq, speeds [m/s]) of a LEGS payload (the inverse of legs_frame up to the Q15 rounding)."""
    if len(payload) != LEGS_LEN:
        raise ProtocolError(f"LEGS payload of {len(payload)} bytes: {LEGS_LEN} expected")
    f = struct.unpack(f"<H{N_LEGS}h", payload)
    return f[0], np.array(f[1:], dtype=np.float64) / 32767.0 * full_speed


def pong_version(frame: Frame, sent: bytes) -> int:
    """The robot's protocol version from its PONG to a PING of payload ``sent``: the byte after the echo
    (protocol >= 5); a bare echo is a robot of protocol 4 or older, which has no LEGS frame."""
    if frame.type != MSG_PONG or frame.payload[:len(sent)] != sent:
        raise ProtocolError(f"not the PONG of this PING: type 0x{frame.type:02x}, payload {frame.payload.hex()}")
    return frame.payload[len(sent)] if len(frame.payload) == len(sent) + 1 else 4


def stop_frame(seq: int) -> bytes:
    """STOP: every leg stops until the next HEADING."""
    return encode_frame(MSG_STOP, seq)


def ping_frame(seq: int, payload: bytes = b"") -> bytes:
    """PING: the robot answers with a PONG echoing ``payload`` (<= 32 bytes) and ``seq``."""
    if len(payload) > 32:
        raise ProtocolError(f"ping payload of {len(payload)} bytes: at most 32")
    return encode_frame(MSG_PING, seq, payload)


# ------------------------------------------------------------------------------------- robot messages
@dataclass(frozen=True)
class Telemetry:
    """Decoded TELEMETRY (54- or 50-byte payload, docs/protocol.md).

    time_ms [ms] since reset; faults (FAULT_* bits); mode (MODE_*); last_seq: seq of the newest good
    host frame; attitude (w, x, y, z) the law used; heading [rad]; duty (12,) applied PWM [-1, 1]
    (+ = extend; 0 = off or held at a stop); leg_extension (12,) [m] estimated extension from the
    retracted stop (nan = not known yet); imu_good / imu_bad (checksum or content) packets;
    host_bad: bad host frames; dead_legs: bit n = the law holds leg n dead (GAIT dead_stalls > 0);
    legs_seq: stream seq of the newest LEGS frame taken; legs_stale: LEGS frames dropped as stale or
    out of order. seq: the robot's telemetry counter.
    """

    seq: int
    time_ms: int
    faults: int
    mode: int
    last_seq: int
    attitude: NDArray[np.float64]
    heading: float
    duty: NDArray[np.float64]
    leg_extension: NDArray[np.float64]
    imu_good: int
    imu_bad: int
    host_bad: int
    dead_legs: int = 0
    legs_seq: int = 0
    legs_stale: int = 0

    @property
    def fault_names(self) -> list[str]:
        return [name for bit, name in FAULT_NAMES.items() if self.faults & bit]

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"mode{self.mode}")

    def to_dict(self) -> dict[str, Any]:
        return {"seq": self.seq, "time_ms": self.time_ms, "faults": self.fault_names, "mode": self.mode_name,
                "last_seq": self.last_seq, "attitude": self.attitude.tolist(), "heading": self.heading,
                "duty": self.duty.tolist(),
                "leg_extension_m": [None if math.isnan(x) else x for x in self.leg_extension.tolist()],
                "imu_good": self.imu_good, "imu_bad": self.imu_bad, "host_bad": self.host_bad,
                "dead_legs": [n for n in range(N_LEGS) if self.dead_legs >> n & 1],
                "legs_seq": self.legs_seq, "legs_stale": self.legs_stale}


_TEL = struct.Struct("<IHBB4hh12b12BHHHHHH")


assert _TEL.size == TELEMETRY_LEN


def decode_telemetry(frame: Frame) -> Telemetry:
    """A TELEMETRY frame of 54 bytes (in a LEGS stream) or 50 (protocol 4's layout, sent outside one, and
    by protocol 3-4 robots: legs_seq = legs_stale = 0). Another length is an older robot's layout:
    ProtocolVersionError naming its protocol."""
    n = len(frame.payload)
    if frame.type == MSG_TELEMETRY and n in TELEMETRY_LEN_OLD:
        raise version_mismatch(TELEMETRY_LEN_OLD[n], what=f"its TELEMETRY has {n} bytes, "
                               f"protocol {PROTOCOL_VERSION}'s {TELEMETRY_LEN_BASE} or {TELEMETRY_LEN}")
    if frame.type != MSG_TELEMETRY or n not in (TELEMETRY_LEN, TELEMETRY_LEN_BASE):
        raise ProtocolError(f"not a telemetry frame of protocol {PROTOCOL_VERSION}: type 0x{frame.type:02x}, "
                            f"{n} bytes ({TELEMETRY_LEN_BASE} or {TELEMETRY_LEN} expected)")
    f = _TEL.unpack(frame.payload if n == TELEMETRY_LEN else frame.payload + bytes(TELEMETRY_LEN - n))
    lengths = np.array([np.nan if x == LEG_UNKNOWN else x * 1e-3 for x in f[21:33]])
    return Telemetry(seq=frame.seq, time_ms=f[0], faults=f[1], mode=f[2], last_seq=f[3],
                     attitude=np.array(f[4:8], dtype=np.float64) / 32767.0, heading=f[8] * 1e-4,
                     duty=np.array(f[9:21], dtype=np.float64) / 100.0, leg_extension=lengths,
                     imu_good=f[33], imu_bad=f[34], host_bad=f[35], dead_legs=f[36], legs_seq=f[37],
                     legs_stale=f[38])


def encode_telemetry(t: Telemetry, legs: bool = True) -> bytes:
    """The payload of ``t`` (the inverse of decode_telemetry up to rounding; used for vectors and tests):
    54 bytes, or with ``legs`` False the 50 of protocol 4's layout (no legs_seq, legs_stale)."""
    ext = [LEG_UNKNOWN if math.isnan(x) else int(round(x * 1e3)) for x in t.leg_extension]
    q = [int(round(c * 32767.0)) for c in t.attitude]
    duty = [int(round(d * 100.0)) for d in t.duty]
    return _TEL.pack(t.time_ms, t.faults, t.mode, t.last_seq, *q, int(round(t.heading * 1e4)), *duty, *ext,
                     t.imu_good, t.imu_bad, t.host_bad, t.dead_legs, t.legs_seq, t.legs_stale
                     )[:TELEMETRY_LEN if legs else TELEMETRY_LEN_BASE]


@dataclass(frozen=True)
class Ack:
    seq: int
    type: int
    status: int

    @property
    def ok(self) -> bool:
        return self.status == ACK_OK


def decode_ack(frame: Frame) -> Ack:
    if frame.type != MSG_ACK or len(frame.payload) != 2:
        raise ProtocolError(f"not an ACK frame: type 0x{frame.type:02x}, {len(frame.payload)} bytes")
    return Ack(frame.seq, frame.payload[0], frame.payload[1])


def decode(frame: Frame) -> Telemetry | Ack | Frame:
    """The message in a robot frame (Telemetry, Ack), or the frame itself (PONG, unknown types)."""
    if frame.type == MSG_TELEMETRY:
        return decode_telemetry(frame)
    if frame.type == MSG_ACK:
        return decode_ack(frame)
    return frame


__all__ = [
    "Ack",
    "GAIT_FIELDS",
    "GAIT_LEN",
    "PROTOCOL_VERSION",
    "Frame",
    "FrameDecoder",
    "ProtocolError",
    "ProtocolVersionError",
    "Telemetry",
    "crc16",
    "decode",
    "decode_ack",
    "decode_telemetry",
    "encode_frame",
    "encode_telemetry",
    "gait_frame",
    "gait_params_frame",
    "heading_frame",
    "legs_frame",
    "legs_speeds",
    "ping_frame",
    "pong_version",
    "stop_frame",
    "version_mismatch",
]
