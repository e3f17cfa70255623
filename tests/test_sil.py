"""The real firmware ELF on simavr (software in the loop, firmware/sil/): IMU parsing, host protocol
(byte-exact vectors), pin outputs for hand-computed attitudes, failsafe timings, cycles per control update
and a closed-loop run moving the robot forward. Skips with the reason when avr-gcc or libsimavr is missing."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

import echinus as ec
from echinus.control import gait as G
from echinus.hw import firmware as fwm
from echinus.hw import sil
from echinus.hw import wire as P
from echinus.hw import wit as W

ROOT = pathlib.Path(__file__).resolve().parents[1]
VECTORS = json.loads((ROOT / "tests" / "vectors" / "protocol.json").read_text())
ALPHA, BETA = math.radians(15.0), math.radians(75.0)


@pytest.fixture(scope="module")
def artifacts(firmware_build: tuple[pathlib.Path, pathlib.Path]) -> tuple[pathlib.Path, pathlib.Path]:
    return firmware_build


class Rig:
    """The chip with an IMU stream and a host link, stepped in 1 ms slices."""

    def __init__(self, artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
        self.fw = fwm.Firmware(*artifacts)
        self.dec = P.FrameDecoder()
        self.frames: list[P.Frame] = []
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.imu_on = True
        self.kinds = ("quat",)
        self.seq = 0
        self.heading_every: float | None = 0.1  # [s] or None: host silent
        self.heading = 0.0
        self._next_imu = 0.0
        self._next_head = 0.0
        self.last_imu_write = self.last_head_write = 0.0
        self.fw.run_for(0.005)  # boot

    @property
    def t(self) -> float:
        return self.fw.time

    def imu_bytes(self) -> bytes:
        out = b""
        for k in self.kinds:
            out += W.wit_quaternion_packet(self.q) if k == "quat" else W.wit_angle_packet(*W.quat_to_wit_angles(self.q))
        return out

    def send(self, frame: bytes) -> None:
        self.fw.write(0, frame)
        self.seq = (self.seq + 1) & 0xFF

    def run(self, seconds: float, sample: list | None = None) -> None:
        end = self.t + seconds
        while self.t < end - 1e-9:
            if self.imu_on and self.t >= self._next_imu - 1e-9:
                self.fw.write(1, self.imu_bytes())
                self.last_imu_write = self.t
                self._next_imu += 0.01
            if self.heading_every is not None and self.t >= self._next_head - 1e-9:
                self.send(P.heading_frame(self.seq, self.heading))
                self.last_head_write = self.t
                self._next_head = self.t + self.heading_every
            self.fw.run_for(0.001)
            if sample is not None:
                sample.append((self.t, self.fw.legs()))
        self.frames += self.dec.feed(self.fw.read(0))

    def telemetry(self) -> P.Telemetry:
        return [P.decode_telemetry(f) for f in self.frames if f.type == P.MSG_TELEMETRY][-1]

    def close(self) -> None:
        self.fw.close()


@pytest.fixture
def rig(artifacts: tuple[pathlib.Path, pathlib.Path]) -> Rig:
    r = Rig(artifacts)
    yield r
    r.close()


def expected(q: np.ndarray, psi: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference commands (+-1) of Eq. 19 and whether each leg is clear of a region boundary."""
    spec = ec.RobotSpec.paper12()
    r = G.forward_direction(spec.leg_directions, q, psi)
    i, j, k = r[:, 0], r[:, 1], r[:, 2]
    margin = np.minimum.reduce([np.abs(k), np.abs(i * i + j * j - math.cos(ALPHA) ** 2), np.abs(i + math.cos(BETA)),
                                np.abs(i)])
    return np.sign(G.region_speeds(r, ALPHA, BETA, 1.0)), margin > 5e-3


def test_boot_is_idle_with_faults_and_legs_off(rig: Rig) -> None:
    rig.imu_on, rig.heading_every = False, None
    rig.run(0.3)
    t = rig.telemetry()
    assert t.mode == P.MODE_IDLE
    assert t.faults & P.FAULT_IMU_SILENT and t.faults & P.FAULT_HOST_SILENT
    assert np.all(rig.fw.legs() == 0)
    assert 200 < t.time_ms <= 305  # millis() runs at 1 kHz of simulated time


def test_imu_packets_good_corrupt_split_and_garbage(rig: Rig) -> None:
    rig.imu_on = False
    q = np.array([math.cos(0.4), 0.0, math.sin(0.4), 0.0])
    good = W.wit_quaternion_packet(q)
    bad = bytearray(good)
    bad[5] ^= 0x01  # data bit flip, checksum now wrong
    stream = b"\x13\x55\x00\x55\x21" + bytes(bad) + good[:4]  # garbage, a corrupt packet, half a packet ...
    rig.fw.write(1, stream)
    rig.run(0.01)
    rig.fw.write(1, good[4:] + W.wit_angle_packet(0.1, 0.2, 0.3) + good)  # ... its rest later (split)
    rig.run(0.02)
    t = rig.telemetry()
    assert t.imu_good == 3 and t.imu_bad == 1
    np.testing.assert_allclose(t.attitude, q, atol=2e-4)


def test_corrupt_host_input_never_moves_a_leg(rig: Rig) -> None:
    rig.heading_every = None
    rng = np.random.default_rng(11)
    samples: list = []
    for n in range(40):
        f = bytearray(P.heading_frame(n, 0.3))
        f[int(rng.integers(2, len(f)))] ^= 1 << int(rng.integers(0, 8))  # one flipped bit
        rig.fw.write(0, bytes(f) + bytes(rng.integers(0, 256, 8, dtype=np.uint8)))
        rig.run(0.02, samples)
    assert all(np.all(legs == 0) for _, legs in samples)
    t = rig.telemetry()
    assert t.mode == P.MODE_IDLE and t.host_bad >= 30
    rig.send(P.heading_frame(rig.seq, 0.3))  # one good frame: now it moves
    rig.run(0.03)
    assert np.all(np.abs(rig.fw.legs()) == 1.0)


def test_invalid_attitude_content_is_ignored(rig: Rig) -> None:
    rig.run(0.1)
    assert np.any(rig.fw.legs() != 0)
    rig.q = np.zeros(4)  # checksum fine, not a rotation: treated as no attitude at all
    samples: list = []
    rig.run(0.2, samples)
    assert np.all(samples[-1][1] == 0)
    t = rig.telemetry()
    assert t.faults & P.FAULT_IMU_SILENT and t.imu_bad >= 15


@pytest.mark.parametrize("case", ["identity", "yaw90", "roll30", "tilted", "random"])
def test_pins_for_hand_computed_attitudes(rig: Rig, case: str) -> None:
    rng = np.random.default_rng(5)
    q, psi = {
        "identity": (np.array([1.0, 0, 0, 0]), 0.0),
        "yaw90": (np.array([math.sqrt(0.5), 0, 0, math.sqrt(0.5)]), math.pi / 2),  # same frame as identity
        "roll30": (np.array([math.cos(math.radians(15)), math.sin(math.radians(15)), 0, 0]), 0.0),
        "tilted": (W.wit_angles_to_quat(0.2, -0.4, 1.0), -2.0),
        "random": (rng.normal(size=4), 2.5),
    }[case]
    q = q / np.linalg.norm(q)
    rig.q, rig.heading = q, psi
    rig.run(0.1)
    legs = rig.fw.legs()
    want, clear = expected(q, psi)
    assert clear.sum() >= 6  # (the margin test is conservative: it takes every boundary)
    np.testing.assert_array_equal(np.sign(legs)[clear], want[clear])
    assert np.all(np.abs(legs) == 1.0)  # full speed: duty 100 %
    if case in ("identity", "yaw90"):
        # By hand, Eq. (19) with cos^2(15 deg) = 0.933, cos(75 deg) = 0.259, legs of RobotSpec.paper12:
        # leg 5 d = (0.982, 0, -0.188): k < 0, i^2 + j^2 = 0.965 >= 0.933, i > 0 -> region 4, extend;
        # leg 2 d = (-0.607, 0, -0.795): i^2 + j^2 = 0.368 < 0.933, i <= -0.259 -> region 2, extend (push);
        # leg 0 d = (0.304, -0.526, -0.795): i^2 + j^2 = 0.368 < 0.933, i > -0.259 -> region 1, retract;
        # leg 8 d = (-0.982, 0, 0.188): k > 0, i < 0 -> region 3, retract; leg 11 (0.607, 0, 0.795): extend.
        assert (legs[5], legs[2], legs[0], legs[8], legs[11]) == (1.0, 1.0, -1.0, -1.0, 1.0)


def test_angle_packets_alone_drive_the_law(rig: Rig) -> None:
    rig.kinds = ("angle",)
    rig.q = W.wit_angles_to_quat(0.3, 0.1, -0.7)
    rig.heading = 1.0
    rig.run(0.1)
    want, clear = expected(rig.q, 1.0)
    np.testing.assert_array_equal(np.sign(rig.fw.legs())[clear], want[clear])


def _first_stop(samples: list, after: float) -> float:
    for t, legs in samples:
        if t > after and np.all(legs == 0):
            return t
    raise AssertionError("the legs never stopped")


def test_failsafe_imu_silent_after_100ms(rig: Rig) -> None:
    rig.run(0.2)
    assert np.any(rig.fw.legs() != 0)
    rig.imu_on = False
    t_last = rig.last_imu_write + 11 * 10 / 115200  # the last packet is in
    samples: list = []
    rig.run(0.2, samples)
    dt = _first_stop(samples, t_last) - t_last
    assert 0.100 <= dt <= 0.103
    t = rig.telemetry()
    assert t.faults & P.FAULT_IMU_SILENT and t.mode == P.MODE_FAILSAFE
    rig.imu_on = True
    rig._next_imu = rig.t
    rig.run(0.05)
    assert np.any(rig.fw.legs() != 0) and not rig.telemetry().faults & P.FAULT_IMU_SILENT


def test_failsafe_host_silent_after_1s(rig: Rig) -> None:
    rig.run(0.2)
    rig.heading_every = None
    t_last = rig.last_head_write + 11 * 10 / 115200  # the last frame is in
    samples: list = []
    rig.run(1.1, samples)
    dt = _first_stop(samples, t_last) - t_last
    assert 1.000 <= dt <= 1.003
    t = rig.telemetry()
    assert t.faults & P.FAULT_HOST_SILENT and t.mode == P.MODE_IDLE
    rig.run(0.2)
    assert np.all(rig.fw.legs() == 0)  # the IMU alone does not restart it
    rig.heading_every = 0.1
    rig.run(0.05)
    assert np.any(rig.fw.legs() != 0)


@pytest.mark.parametrize("ex", VECTORS["exchanges"], ids=lambda v: v["name"])
def test_byte_exact_replies(rig: Rig, ex: dict) -> None:
    rig.imu_on, rig.heading_every = False, None
    rig.fw.write(0, bytes.fromhex(ex["request"]))
    rig.run(0.02)
    replies = [P.encode_frame(f.type, f.seq, f.payload).hex() for f in rig.frames if f.type != P.MSG_TELEMETRY]
    assert replies == [ex["reply"]]


def test_stop_and_gait_params(rig: Rig) -> None:
    rig.run(0.1)
    assert np.any(rig.fw.legs() != 0)
    rig.heading_every = None
    rig.send(P.stop_frame(rig.seq))
    rig.run(0.03)
    assert np.all(rig.fw.legs() == 0) and rig.telemetry().mode == P.MODE_IDLE
    rig.send(P.gait_frame(rig.seq, ALPHA, BETA, 0.028))  # half speed
    rig.heading_every = 0.1
    rig.run(0.05)
    assert np.allclose(np.abs(rig.fw.legs()), 0.5, atol=1.5e-3)


def _rolling_legs(artifacts: tuple[pathlib.Path, pathlib.Path], still_distance: float) -> np.ndarray:
    """Leg outputs every 10 ms over 3.6 s while the attitude rolls about world x at 0.3 rad/s, after a GAIT
    with the default law but the given still_distance [centre heights]."""
    r = Rig(artifacts)
    try:
        r.heading_every = None
        r.send(P.gait_frame(r.seq, ALPHA, BETA, 0.056, still_distance=still_distance))
        r.heading_every = 0.1
        out = []
        for k in range(360):
            r.q = np.array([math.cos(0.0015 * k), math.sin(0.0015 * k), 0.0, 0.0])
            r.run(0.01)
            out.append(r.fw.legs())
        acks = [P.decode_ack(f) for f in r.frames if f.type == P.MSG_ACK]
        assert [(a.type, a.status) for a in acks] == [(P.MSG_GAIT, P.ACK_OK)]
        return np.array(out)
    finally:
        r.close()


def test_gait_frame_still_distance_reaches_the_law(artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
    """The host's still_distance is honoured (protocol 2; version 1 had no field for it). Rolling 0.3 rad/s
    about the heading axis is a sideways move of 0.3 centre heights/s: with still_distance 0.2 the robot
    counts as moving (the still timer restarts every ~0.7 s, no kick); with 2.0 it stays "still" and the
    watchdog kicks the heading by 45 deg after stall_time = 3 s. Same inputs: identical outputs until then."""
    a = _rolling_legs(artifacts, 0.2)
    b = _rolling_legs(artifacts, 2.0)
    assert np.array_equal(a[:290], b[:290])  # before 2.9 s the watchdog state does not reach the outputs
    assert not np.array_equal(a[300:], b[300:])  # the kick at 3 s changes the commands


def test_cycles_per_control_update(rig: Rig) -> None:
    rig.q = W.wit_angles_to_quat(0.2, -0.1, 0.5)
    rig.run(0.5)
    c = fwm.update_cycles(*rig.fw.markers())
    print(f"\ncycles per 12-leg control update: {c}")
    assert c["law"]["n"] >= 45
    # Measured (docs/firmware.md): law ~18 k, whole update ~21 k cycles at 16 MHz (the float law: ~53 k).
    assert c["law"]["max"] < 24000 and c["update"]["max"] < 28000


def test_closed_loop_sil_moves_the_robot_forward(artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
    from echinus.control.routes import Route
    from echinus.eval.scoring import score_run

    path = Route.line(2.0)
    fw = fwm.Firmware(*artifacts)
    run = sil.run_sil(path, timeout=4.0, seed=1, firmware=fw)
    fw.close()
    spec = ec.RobotSpec.paper12()
    s = score_run(run, path, spec)
    assert run.position[-1, 0] - run.position[0, 0] > 0.1  # [m] in 4 s (pure simulation: about 0.19 m)
    assert s.mean_cross_track < 0.02
    assert run.extra["gait_ack"] == [P.ACK_OK]
    assert run.extra["faults_seen"] == []
    assert np.all(np.isin(np.abs(run.commands[50:]), [0.0, spec.leg_speed]))


def _wit_q(q: np.ndarray) -> np.ndarray:
    """The attitude the firmware decodes from a WIT quaternion packet of q (quantised, normalised)."""
    r = np.array([round(float(c) * 32768.0) for c in q]) / 32768.0
    return r / np.linalg.norm(r)


def test_dead_leg_detection_on_the_firmware_matches_the_law_and_fits_the_cycle_budget(rig: Rig) -> None:
    """GAIT dead_stalls = 1 and the robot held still: at each stall the firmware blames the legs that were
    pushing (the NumPy law on the same attitude, at the firmware's 100 Hz, names the same legs), reports
    them in TELEMETRY's dead-leg mask, and the update with detection and the re-planned frame stays within
    the 16,000-cycle budget (1 ms at 16 MHz)."""
    spec = ec.RobotSpec.paper12()
    g = G.GaitParams(dead_stalls=1)
    rig.send(P.gait_params_frame(rig.seq, g, spec))
    rig.q = W.wit_angles_to_quat(0.2, -0.1, 0.5)
    rig.run(8.0)
    law = G.Gait(spec, g)
    for _ in range(800):
        law(_wit_q(rig.q), 0.0, 0.01)
    want = {n for n in range(12) if law.state.blame[0, n] >= 1}
    got = set(rig.telemetry().to_dict()["dead_legs"])
    assert want and got == want
    c = fwm.update_cycles(*rig.fw.markers())
    print(f"\ncycles per control update with dead-leg detection: {c}")
    assert c["update"]["max"] <= 16000


def test_escape_on_the_firmware_follows_the_law_and_fits_the_cycle_budget(rig: Rig) -> None:
    """GAIT escape_kicks = 1, escape_retract = 1 s (and dead_stalls = 1, the dearest path) with the robot
    held still: stalls at 3 s (a kick), 6 s (the first failed kick: an escape, 4 s, its first second with
    every leg retracting) and 10 s (another). The NumPy law at the firmware's 100 Hz retracts every leg in
    [6.02, 7.03) and [10.03, 11.04) s; the firmware drives no leg outwards in those windows (held legs
    read 0) and does outside them; every update stays within 16,000 cycles."""
    spec = ec.RobotSpec.paper12()
    g = G.GaitParams(dead_stalls=1, escape_kicks=1, escape_retract=1.0)
    rig.send(P.gait_params_frame(rig.seq, g, spec))
    rig.q = W.wit_angles_to_quat(0.2, -0.1, 0.5)
    t0, samples = rig.t, []
    rig.run(12.0, sample=samples)
    law = G.Gait(spec, g)
    back = np.array([np.all(law(_wit_q(rig.q), 0.0, 0.01) < 0) for _ in range(1200)])
    k = np.flatnonzero(np.diff(back.astype(int))) + 1
    assert k.tolist() == [602, 703, 1003, 1104]  # law calls (x 10 ms) where all-retract starts / ends
    ts = np.array([s[0] for s in samples]) - t0
    duty = np.array([s[1] for s in samples])
    for lo, hi, out in ((5.5, 5.99, True), (6.07, 7.0, False), (7.1, 9.9, True), (10.08, 11.0, False)):
        m = (ts > lo) & (ts < hi)
        assert bool(np.any(duty[m] > 0)) == out, (lo, hi)
        assert np.any(duty[m] < 0)  # and legs do move (not all held)
    c = fwm.update_cycles(*rig.fw.markers())
    print(f"\ncycles per control update with the escape and dead-leg detection: {c}")
    assert c["update"]["n"] >= 1150 and c["update"]["max"] <= 16000


def test_yaw_align_turns_the_law_into_the_imu_frame(artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
    """An IMU reading q_z(yaw) q with YAW_ALIGN yaw drives the legs as the reading q without it; an
    out-of-range yaw is refused (ACK bad value) and changes nothing."""
    yaw = 0.3
    q = W.wit_angles_to_quat(0.25, -0.15, 0.4)
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    a, b = Rig(artifacts), Rig(artifacts)
    try:
        a.q = q
        b.q = np.array([qz[0] * q[0] - qz[3] * q[3], qz[0] * q[1] - qz[3] * q[2], qz[0] * q[2] + qz[3] * q[1],
                        qz[0] * q[3] + qz[3] * q[0]])
        b.send(P.encode_frame(P.MSG_YAW_ALIGN, 30, np.float32(4.0).tobytes()))
        b.send(P.yaw_align_frame(31, yaw))
        a.heading = b.heading = 0.7
        a.run(0.3)
        b.run(0.3)
        acks = [P.decode_ack(f) for f in b.frames if f.type == P.MSG_ACK]
        assert [(k.seq, k.status) for k in acks] == [(30, P.ACK_BAD_VALUE), (31, P.ACK_OK)]
        np.testing.assert_array_equal(np.sign(a.fw.legs()), np.sign(b.fw.legs()))
        assert np.any(a.fw.legs() != 0)
    finally:
        a.close()
        b.close()


def test_closed_loop_sil_sends_the_yaw_alignment_as_yaw_align_frames(
        artifacts: tuple[pathlib.Path, pathlib.Path]) -> None:
    """The IMU 30 deg off the camera (faults.YawMisalignment): the host's yaw alignment sends its estimates
    as YAW_ALIGN frames, the chip ACKs every one ok, and the last one is the offset within 6 deg (one or two
    0.15 m windows, 5 deg std each, in 16 s). The whole line: docs/firmware.md (8.0 -> 2.5 cm)."""
    from echinus.control.routes import Route
    from echinus.sim.faults import Faults, YawMisalignment

    fw = fwm.Firmware(*artifacts)
    run = sil.run_sil(Route.line(2.0), timeout=16.0, seed=0, plant="prototype", firmware=fw,
                      faults=Faults([YawMisalignment(math.radians(30.0))]))
    fw.close()
    sent = run.extra["yaw_align_sent"]
    assert len(sent) >= 1 and run.extra["yaw_align_ack"] == [P.ACK_OK] * len(sent)
    assert abs(math.degrees(sent[-1]) - 30.0) < 6.0
    assert run.yaw_estimate is not None and float(run.yaw_estimate[-1]) == sent[-1]
