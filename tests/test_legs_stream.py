"""The LEGS stream (protocol 5) on the real firmware ELF (simavr): the host's leg speeds reach the pins,
stale and out-of-order frames are dropped, the stream's failsafe stops the legs, HEADING and STOP take the
legs back, a leg is held at its stroke end, and the control update stays within its cycle budget.
Skips with the reason when avr-gcc or libsimavr is missing."""

from __future__ import annotations

import pathlib
import struct

import numpy as np
import pytest

from echinus.control.gait import GaitParams
from echinus.hw import firmware as fwm
from echinus.hw import wire as P
from echinus.hw import wit as W
from echinus.model.robot import RobotSpec

V_FULL = 0.056  # [m/s] RobotSpec.paper12().leg_speed, the firmware's ECHINUS_LEG_SPEED_FULL
TOP = 799  # ECHINUS_PWM_TOP: one PWM count is 1/799 of the full duty
# the pins' duty is (counts + 1) / 800 in fast-PWM mode 14 (counts = round(fraction * 799)): off by at most
# 1.5 steps of 800, as for the law's speeds (tests/test_sil.py::test_stop_and_gait_params)
PIN_TOL = 1.5 / 800 + 1e-9
FRAME_S = (P.OVERHEAD + P.LEGS_LEN) * 10 / 115200  # [s] a LEGS frame on the wire (8N1)


class Stream:
    """The chip with a 100 Hz IMU (optional) and a host streaming LEGS at ``rate``, stepped in 1 ms."""

    def __init__(self, artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
        self.fw = fwm.Firmware(*artifacts)
        self.dec = P.FrameDecoder()
        self.frames: list[P.Frame] = []
        self.seq = 0
        self.stream = 0
        self.speeds = np.zeros(P.N_LEGS)
        self.rate: float | None = 100.0  # [Hz] or None: the stream stalls
        self.imu_on = True
        self.last_frame_in = 0.0
        self._next = self._next_imu = 0.0
        self.fw.run_for(0.005)  # boot

    @property
    def t(self) -> float:
        return self.fw.time

    def send(self, frame: bytes) -> None:
        self.fw.write(0, frame)
        self.seq = (self.seq + 1) & 0xFF

    def legs(self, speeds: np.ndarray, stream: int | None = None) -> None:
        self.stream = (self.stream + 1) & 0xFFFF if stream is None else stream
        self.send(P.legs_frame(self.seq, self.stream, speeds, V_FULL))
        self.last_frame_in = self.t + FRAME_S  # its last byte is in by then

    def run(self, seconds: float, sample: list | None = None) -> None:
        end = self.t + seconds
        while self.t < end - 1e-9:
            if self.imu_on and self.t >= self._next_imu - 1e-9:
                self.fw.write(1, W.wit_quaternion_packet([1.0, 0.0, 0.0, 0.0]))
                self._next_imu += 0.01
            if self.rate is not None and self.t >= self._next - 1e-9:
                self.legs(self.speeds)
                self._next = self.t + 1.0 / self.rate
            self.fw.run_for(0.001)
            if sample is not None:
                sample.append((self.t, self.fw.legs()))
        self.frames += self.dec.feed(self.fw.read(0))

    def telemetry(self) -> P.Telemetry:
        return [P.decode_telemetry(f) for f in self.frames if f.type == P.MSG_TELEMETRY][-1]

    def acks(self) -> list[P.Ack]:
        return [P.decode_ack(f) for f in self.frames if f.type == P.MSG_ACK]


@pytest.fixture
def rig(firmware_build: tuple[pathlib.Path, pathlib.Path]) -> Stream:
    r = Stream(firmware_build)
    yield r
    r.fw.close()


SPEEDS = np.array([1.0, -0.5, 0.0, 0.25, -1.0, 0.1, 0.0, 0.0, 0.75, -0.75, 0.01, -0.3]) * V_FULL


def test_leg_speeds_reach_the_pins_without_an_imu(rig: Stream) -> None:
    """Open loop needs no attitude: with the IMU silent the pins follow the stream (to PIN_TOL)."""
    rig.imu_on = False
    rig.speeds = SPEEDS
    rig.run(0.1)
    np.testing.assert_allclose(rig.fw.legs(), SPEEDS / V_FULL, atol=PIN_TOL)
    t = rig.telemetry()
    assert t.mode == P.MODE_LEGS and t.faults & P.FAULT_IMU_SILENT and t.legs_seq >= 8
    np.testing.assert_allclose(t.duty, SPEEDS / V_FULL, atol=0.011)  # whole per cent, truncated
    assert rig.acks() == []  # a LEGS frame has no reply


def test_stale_and_out_of_order_frames_are_dropped(rig: Stream) -> None:
    rig.rate = None
    a, b = SPEEDS, -SPEEDS
    rig.legs(a, stream=100)
    rig.run(0.01)
    rig.legs(b, stream=99)  # older: dropped
    rig.legs(b, stream=100)  # the same again: dropped
    rig.run(0.03)  # a telemetry frame after them (every 20 ms)
    np.testing.assert_allclose(rig.fw.legs(), a / V_FULL, atol=PIN_TOL)
    assert rig.telemetry().legs_stale == 2 and rig.telemetry().legs_seq == 100
    rig.legs(b, stream=101)
    rig.run(0.01)
    np.testing.assert_allclose(rig.fw.legs(), b / V_FULL, atol=PIN_TOL)
    rig.legs(a, stream=65535)  # 65535 - 101 is negative as an int16: an old frame, dropped
    rig.run(0.01)
    np.testing.assert_allclose(rig.fw.legs(), b / V_FULL, atol=PIN_TOL)
    rig.legs(a, stream=101 + 32767)  # the newest a signed 16-bit difference can tell
    rig.run(0.03)
    np.testing.assert_allclose(rig.fw.legs(), a / V_FULL, atol=PIN_TOL)
    assert rig.telemetry().legs_stale == 3


def _first_stop(samples: list, after: float) -> float:
    for t, legs in samples:
        if t > after and np.all(legs == 0):
            return t
    raise AssertionError("the legs never stopped")


def test_a_stalled_stream_stops_the_legs_within_the_failsafe_time(rig: Stream) -> None:
    rig.speeds = SPEEDS
    rig.run(0.3)
    assert np.any(rig.fw.legs() != 0)
    rig.rate = None
    t_last = rig.last_frame_in
    samples: list = []
    rig.run(0.3, samples)
    dt = _first_stop(samples, t_last) - t_last
    assert P.LEGS_TIMEOUT <= dt <= P.LEGS_TIMEOUT + 0.003  # 1 ms sampling, one main-loop pass
    t = rig.telemetry()
    assert t.faults & P.FAULT_LEGS_SILENT and t.mode == P.MODE_IDLE and not t.faults & P.FAULT_HOST_SILENT
    old = rig.stream
    rig.legs(SPEEDS, stream=old)  # a late frame of the stalled stream does not restart it
    rig.run(0.02)
    assert np.all(rig.fw.legs() == 0)
    rig.rate = 100.0  # a newer one does, and clears the fault
    rig.run(0.045)  # two telemetry periods: the newest frame was sent after the clearing
    assert np.any(rig.fw.legs() != 0) and not rig.telemetry().faults & P.FAULT_LEGS_SILENT


def test_heading_and_stop_take_the_legs_back(rig: Stream) -> None:
    rig.speeds = SPEEDS
    rig.run(0.05)
    rig.rate = None
    rig.send(P.heading_frame(rig.seq, 0.0))  # the law drives (identity attitude: every leg at +-v_full)
    rig.run(0.05)
    assert rig.telemetry().mode == P.MODE_RUN
    np.testing.assert_allclose(np.abs(rig.fw.legs()), 1.0, atol=1.5e-3)
    rig.send(P.stop_frame(rig.seq))
    rig.run(0.05)
    assert rig.telemetry().mode == P.MODE_IDLE and np.all(rig.fw.legs() == 0)
    rig.legs(SPEEDS, stream=0)  # STOP ended the stream: any stream_seq starts a new one
    rig.run(0.02)
    assert rig.telemetry().mode == P.MODE_LEGS and np.any(rig.fw.legs() != 0)


@pytest.mark.parametrize("fraction", [1.0, 0.5])
def test_a_leg_is_held_at_its_stroke_end(rig: Stream, fraction: float) -> None:
    """Driven on, a leg whose length is not known yet (so: assumed at the far end) is cut once it was driven
    ECHINUS_END_MARGIN = 30 % of the 0.2 m stroke past its estimated stop, at any commanded speed."""
    rig.speeds = np.full(P.N_LEGS, fraction * V_FULL)
    cut = 1.3 * 0.2 / (fraction * V_FULL)  # [s] from the first frame
    t0 = rig.t
    rig.run(cut - 0.1)
    assert np.all(rig.fw.legs() > 0)
    rig.run(0.2)
    assert np.all(rig.fw.legs() == 0)  # held: PWM off
    t = rig.telemetry()
    assert t.mode == P.MODE_LEGS and np.allclose(t.leg_extension, 0.2) and rig.t - t0 < cut + 0.11


def test_update_cycles_in_mode_legs(rig: Stream) -> None:
    """Each update (at a LEGS frame or an IMU packet) stays far below the law's 16,000-cycle budget."""
    rig.speeds = SPEEDS
    rig.run(0.5)
    c = fwm.update_cycles(*rig.fw.markers())
    print(f"\ncycles per control update in mode legs: {c}")
    assert c["update"]["n"] >= 80 and c["law"]["n"] == 0
    assert c["update"]["max"] <= 16000


# Protocol 4's TELEMETRY decoder, as a protocol-4 host has it: exactly 50 bytes, else its ProtocolError.
_TEL_V4 = struct.Struct("<IHBB4hh12b12BHHHH")


def _lengths(rig: Stream, since: int) -> list[int]:
    return [len(f.payload) for f in rig.frames[since:] if f.type == P.MSG_TELEMETRY]


def test_a_protocol_4_host_decodes_every_frame_outside_a_legs_stream(rig: Stream) -> None:
    """Version negotiation (docs/protocol.md): TELEMETRY is protocol 4's 50-byte layout, byte for byte, until
    the host sends LEGS (which a protocol-4 host never does), 54 bytes in the stream, 50 again after STOP;
    so a protocol-4 host's closed loop (GAIT, HEADING, YAW_ALIGN, STOP) reads every frame; its PING gets
    the echo and one byte more: the version."""
    rig.rate = None
    rig.send(P.gait_params_frame(rig.seq, GaitParams(), RobotSpec.paper12()))
    rig.send(P.yaw_align_frame(rig.seq, 0.1))
    rig.send(P.heading_frame(rig.seq, 0.5))
    rig.run(0.1)
    assert [a.status for a in rig.acks()] == [P.ACK_OK, P.ACK_OK]
    tel = [f for f in rig.frames if f.type == P.MSG_TELEMETRY]
    assert len(tel) >= 9 and {len(f.payload) for f in tel} == {P.TELEMETRY_LEN_BASE}
    for f in tel:  # the old decoder's fields are the new decoder's
        old, new = _TEL_V4.unpack(f.payload), P.decode_telemetry(f)
        assert old[2] == new.mode and old[36] == new.dead_legs and (new.legs_seq, new.legs_stale) == (0, 0)
        again = P.decode_telemetry(P.Frame(f.type, f.seq, P.encode_telemetry(new, legs=False)))
        assert new.to_dict() == again.to_dict()
    assert P.decode_telemetry(tel[-1]).mode == P.MODE_RUN
    n = len(rig.frames)
    rig.send(P.ping_frame(rig.seq, b"v4 host"))
    rig.run(0.02)
    (pong,) = [f for f in rig.frames[n:] if f.type == P.MSG_PONG]
    assert pong.payload == b"v4 host" + bytes([P.PROTOCOL_VERSION])
    rig.speeds, rig.rate = SPEEDS, 100.0
    rig.run(0.05)
    rig.rate = None
    n = len(rig.frames)
    rig.run(0.05)
    assert set(_lengths(rig, n)) == {P.TELEMETRY_LEN} and rig.telemetry().legs_seq == rig.stream
    rig.send(P.stop_frame(rig.seq))
    rig.run(0.03)
    n = len(rig.frames)
    rig.run(0.05)
    assert set(_lengths(rig, n)) == {P.TELEMETRY_LEN_BASE}
