"""echinus.hw.wire and echinus.hw.wit: CRC, framing, messages and the WitMotion stream against the byte-exact
vectors (tests/vectors/protocol.json, shared with the firmware tests in test_sil.py)."""

from __future__ import annotations

import json
import math
import pathlib
import struct

import numpy as np
import pytest

from echinus.hw import wire as P
from echinus.hw import wit as W
from echinus.util.validation import ConfigError

VECTORS = json.loads((pathlib.Path(__file__).parent / "vectors" / "protocol.json").read_text())


def test_crc16_check_values() -> None:
    for v in VECTORS["crc16"]:
        assert P.crc16(bytes.fromhex(v["data_hex"])) == v["crc"]
    assert P.crc16(b"123456789") == 0x29B1  # the catalogue check value of CRC-16/CCITT-FALSE


@pytest.mark.parametrize("v", VECTORS["frames"], ids=lambda v: v["name"])
def test_frames_byte_exact(v: dict) -> None:
    a = v["args"]
    if v["kind"] == "heading":
        b = P.heading_frame(a["seq"], a["heading"])
    elif v["kind"] == "gait":
        b = P.gait_frame(**a)
    elif v["kind"] == "stop":
        b = P.stop_frame(a["seq"])
    elif v["kind"] == "yaw_align":
        b = P.yaw_align_frame(a["seq"], a["yaw"])
    elif v["kind"] == "legs":
        b = P.legs_frame(**a)
        stream, speeds = P.legs_speeds(bytes.fromhex(v["hex"])[5:-2], a["full_speed"])
        assert stream == a["stream_seq"]
        np.testing.assert_allclose(speeds, a["speeds"], atol=a["full_speed"] / 32767)  # Q15
    else:
        b = P.ping_frame(a["seq"], bytes.fromhex(a["payload_hex"]))
    assert b.hex() == v["hex"]
    (f,) = P.FrameDecoder().feed(bytes.fromhex(v["hex"]))
    assert f.seq == a["seq"]


def test_heading_frame_layout_by_hand() -> None:
    b = P.heading_frame(7, math.pi / 2)
    assert b[:5] == bytes((0xA5, 0x5A, 0x01, 7, 4))
    assert struct.unpack("<f", b[5:9])[0] == pytest.approx(math.pi / 2, abs=1e-7)
    assert b[9:] == struct.pack("<H", P.crc16(b[2:9]))


def test_exchange_replies_decode() -> None:
    for ex in VECTORS["exchanges"]:
        (f,) = P.FrameDecoder().feed(bytes.fromhex(ex["reply"]))
        (req,) = P.FrameDecoder().feed(bytes.fromhex(ex["request"]))
        assert f.seq == req.seq
        m = P.decode(f)
        if isinstance(m, P.Ack):
            assert m.type == req.type


def test_legs_frame_layout_and_refusals() -> None:
    b = P.legs_frame(9, 513, [0.056] + [0.0] * 10 + [-0.028], 0.056)
    assert b[:5] == bytes((0xA5, 0x5A, P.MSG_LEGS, 9, P.LEGS_LEN)) and len(b) == P.OVERHEAD + 26
    assert struct.unpack("<H12h", b[5:-2]) == (513, 32767, *[0] * 10, -16384)  # -0.5 * 32767 rounds to even
    for bad in ([0.0] * 11, [0.057] + [0.0] * 11, [math.nan] + [0.0] * 11):
        with pytest.raises(P.ProtocolError):
            P.legs_frame(0, 0, bad, 0.056)
    with pytest.raises(P.ProtocolError):
        P.legs_frame(0, 65536, [0.0] * 12, 0.056)


def test_pong_tells_the_protocol_version() -> None:
    assert P.pong_version(P.Frame(P.MSG_PONG, 3, b"echinus\x05"), b"echinus") == 5
    assert P.pong_version(P.Frame(P.MSG_PONG, 3, b"echinus"), b"echinus") == 4  # an old robot echoes only
    with pytest.raises(P.ProtocolError):
        P.pong_version(P.Frame(P.MSG_PONG, 3, b"other"), b"echinus")


def test_telemetry_vector_round_trip() -> None:
    (v,) = VECTORS["telemetry"]
    (f,) = P.FrameDecoder().feed(bytes.fromhex(v["hex"]))
    t = P.decode_telemetry(f)
    assert t.to_dict() == v["fields"]
    assert t.fault_names == ["host_silent"] and t.mode_name == "failsafe"
    assert np.isnan(t.leg_extension[2]) and t.leg_extension[1] == pytest.approx(0.2)
    assert P.encode_frame(P.MSG_TELEMETRY, t.seq, P.encode_telemetry(t)).hex() == v["hex"]


def test_telemetry_of_an_older_protocol() -> None:
    """Protocol 4's 50-byte layout (sent outside a LEGS stream, and by protocol 3-4 robots) decodes with
    legs_seq = legs_stale = 0 and every other field as in the 54-byte frame; protocol 1-2's 48 bytes give the
    version error (what each side speaks, what to do), not a bare "not a telemetry frame"."""
    (v,) = VECTORS["telemetry"]
    (f,) = P.FrameDecoder().feed(bytes.fromhex(v["hex"]))
    assert len(f.payload) == P.TELEMETRY_LEN
    short = P.decode_telemetry(P.Frame(f.type, f.seq, f.payload[:P.TELEMETRY_LEN_BASE]))
    full = dict(v["fields"], legs_seq=0, legs_stale=0)
    assert short.to_dict() == full and (v["fields"]["legs_seq"], v["fields"]["legs_stale"]) != (0, 0)
    assert P.encode_telemetry(short, legs=False) == f.payload[:P.TELEMETRY_LEN_BASE]
    with pytest.raises(P.ProtocolVersionError, match=r"robot speaks protocol 1-2, this host protocol 5 "
                       r"\(its TELEMETRY has 48 bytes.*flash the firmware.*make -C firmware flash"):
        P.decode_telemetry(P.Frame(f.type, f.seq, f.payload[:48]))
    assert issubclass(P.ProtocolVersionError, ConfigError)  # the CLI prints it without a traceback
    for n in (0, 49, 53, 55):
        with pytest.raises(P.ProtocolError, match=f"{n} bytes .50 or 54 expected"):
            P.decode_telemetry(P.Frame(f.type, f.seq, bytes(n)))
    with pytest.raises(P.ProtocolError, match="type 0x82"):
        P.decode_telemetry(P.Frame(P.MSG_ACK, 0, f.payload))


def _stream() -> tuple[bytes, list[bytes]]:
    frames = [bytes.fromhex(v["hex"]) for v in VECTORS["frames"]]
    return b"".join(frames), frames


def test_decoder_split_at_every_byte() -> None:
    data, frames = _stream()
    d = P.FrameDecoder()
    out = []
    for i in range(len(data)):
        out += d.feed(data[i:i + 1])
    assert [P.encode_frame(f.type, f.seq, f.payload) for f in out] == frames
    assert d.bad == 0 and d.garbage == 0


def test_decoder_garbage_and_corruption() -> None:
    data, frames = _stream()
    rng = np.random.default_rng(3)
    garbage = bytes(rng.integers(0, 256, 40, dtype=np.uint8)) + b"\xa5\x5a\x01"  # ends in a false start
    bad = bytearray(frames[0])
    bad[6] ^= 0x10  # payload bit flip: CRC fails
    d = P.FrameDecoder()
    out = d.feed(garbage + bytes(bad) + data)
    assert [P.encode_frame(f.type, f.seq, f.payload) for f in out] == frames
    assert d.bad >= 1 and d.garbage > 0


def test_good_frame_inside_a_bad_one_is_found() -> None:
    inner = P.heading_frame(5, 1.0)
    outer = bytes((0xA5, 0x5A, 0x01, 0x00, 40)) + inner + b"\x00" * 40  # claims 40 bytes, CRC wrong
    out = P.FrameDecoder().feed(outer)
    assert [P.encode_frame(f.type, f.seq, f.payload) for f in out] == [inner]


def test_length_over_max_is_rejected() -> None:
    d = P.FrameDecoder()
    assert d.feed(bytes((0xA5, 0x5A, 0x01, 0x00, 65)) + b"\x00" * 80) == []
    assert d.bad == 1
    with pytest.raises(P.ProtocolError):
        P.encode_frame(1, 0, b"\x00" * 65)
    with pytest.raises(P.ProtocolError):
        P.heading_frame(0, float("nan"))
    with pytest.raises(P.ProtocolError):
        P.gait_frame(0, 0.2, 1.0, 0.05, law="fast")


@pytest.mark.parametrize("v", VECTORS["wit"], ids=lambda v: v["name"])
def test_wit_vectors(v: dict) -> None:
    if v["kind"] == "quat":
        assert W.wit_quaternion_packet(v["q"]).hex() == v["hex"]
    else:
        assert W.wit_angle_packet(*(math.radians(a) for a in v["rpy_deg"])).hex() == v["hex"]
    b = bytes.fromhex(v["hex"])
    assert len(b) == 11 and b[0] == 0x55 and sum(b[:10]) & 0xFF == b[10]


def test_wit_decoder_good_corrupt_split() -> None:
    q = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])
    good = W.wit_quaternion_packet(q)
    ang = W.wit_angle_packet(0.1, -0.2, 2.0)
    bad = bytearray(good)
    bad[10] ^= 0xFF
    stream = b"\x00\x55\x12" + bytes(bad) + good + ang
    d = W.WitDecoder()
    out = []
    for i in range(0, len(stream), 3):  # split packets
        out += d.feed(stream[i:i + 3])
    assert [p.type for p in out] == [W.WIT_QUAT, W.WIT_ANGLE]
    assert d.bad == 1 and d.garbage >= 2
    np.testing.assert_allclose(out[0].quaternion(), q, atol=1e-4)
    np.testing.assert_allclose(W.quat_to_wit_angles(out[1].quaternion()), (0.1, -0.2, 2.0), atol=1e-3)


def test_wit_angles_convention_round_trip() -> None:
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        q2 = W.wit_angles_to_quat(*W.quat_to_wit_angles(q))
        assert abs(abs(float(np.dot(q, q2))) - 1.0) < 1e-9
