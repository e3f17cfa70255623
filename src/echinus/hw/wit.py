"""The WitMotion IMU's serial packets (0x53 angles, 0x59 quaternion), as the robot's firmware reads them
(firmware/src/wit.cpp): encoders for the simulator side of software in the loop, a decoder for tests."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.hw.wire import ProtocolError

WIT_HEADER = 0x55


WIT_ANGLE = 0x53


WIT_QUAT = 0x59


WIT_LEN = 11


# ------------------------------------------------------------------------------------- WitMotion
def _wit_packet(kind: int, values: Iterable[int]) -> bytes:
    vals = [max(-32768, min(32767, int(v))) for v in values]
    body = bytes((WIT_HEADER, kind)) + struct.pack("<4h", *vals)
    return body + bytes((sum(body) & 0xFF,))


def wit_quaternion_packet(q: Any) -> bytes:
    """0x59 packet of a unit quaternion (w, x, y, z) (each component * 32768, saturated)."""
    return _wit_packet(WIT_QUAT, [round(float(c) * 32768.0) for c in q])


def wit_angle_packet(roll: float, pitch: float, yaw: float, temperature_raw: int = 0) -> bytes:
    """0x53 packet of angles [rad] (wrapped to [-pi, pi), each * 32768 / pi)."""
    raw = [round(_wrap(a) / math.pi * 32768.0) for a in (roll, pitch, yaw)]
    return _wit_packet(WIT_ANGLE, [*raw, temperature_raw])


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def quat_to_wit_angles(q: Any) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of (w, x, y, z), z-y-x convention (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    w, x, y, z = (float(c) for c in q)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def wit_angles_to_quat(roll: float, pitch: float, yaw: float) -> NDArray[np.float64]:
    """(w, x, y, z) of z-y-x angles [rad] (the firmware's quat_from_angles)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([cy * cp * cr + sy * sp * sr, cy * cp * sr - sy * sp * cr,
                     cy * sp * cr + sy * cp * sr, sy * cp * cr - cy * sp * sr])


@dataclass(frozen=True)
class WitPacket:
    type: int
    values: tuple[int, int, int, int]

    def quaternion(self) -> NDArray[np.float64]:
        """(w, x, y, z) of a 0x59 packet, or of a 0x53 packet's angles."""
        if self.type == WIT_QUAT:
            return np.array(self.values, dtype=np.float64) / 32768.0
        if self.type == WIT_ANGLE:
            r, p, y = (v / 32768.0 * math.pi for v in self.values[:3])
            return wit_angles_to_quat(r, p, y)
        raise ProtocolError(f"packet type 0x{self.type:02x} carries no attitude")


@dataclass
class WitDecoder:
    """Incremental WitMotion parser, the same algorithm as firmware/src/wit.cpp (counters good, bad,
    garbage)."""

    good: int = 0
    bad: int = 0
    garbage: int = 0
    _buf: bytearray = field(default_factory=bytearray, repr=False)

    def feed(self, data: bytes | bytearray) -> list[WitPacket]:
        out = []
        buf = self._buf
        for b in bytes(data):
            buf.append(b)
            while buf:
                if buf[0] != WIT_HEADER or (len(buf) >= 2 and (buf[1] & 0xF0) != 0x50):
                    self.garbage += 1
                    del buf[0]
                    continue
                if len(buf) < WIT_LEN:
                    break
                if sum(buf[:10]) & 0xFF != buf[10]:
                    self.bad += 1
                    del buf[0]
                    continue
                self.good += 1
                v = struct.unpack("<4h", bytes(buf[2:10]))
                out.append(WitPacket(buf[1], (v[0], v[1], v[2], v[3])))
                buf.clear()
                break
        return out
