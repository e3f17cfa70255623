"""Regenerate tests/vectors/protocol.json (byte-exact frames of docs/protocol.md).

    .venv/bin/python tests/vectors/generate.py [--out FILE]

tests/test_defaults.py regenerates it into a temporary file and compares byte for byte (the JSON must
be up to date with echinus.hw.wire); the "gait defaults" frame must carry the defaults of
echinus/data/defaults.toml (checked there too).

The JSON is committed: it freezes the wire format. tests/test_protocol.py checks echinus.hw.wire against
it, tests/test_sil.py checks the firmware against it (the "exchanges": request bytes -> exact reply).
Only regenerate on a deliberate protocol change (and bump the protocol version in docs/protocol.md).
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import struct
from typing import Any

import numpy as np

from echinus.hw import wire as P
from echinus.hw import wit as W
from echinus.util.files import write_text


def main(path: pathlib.Path | None = None) -> None:
    frames = [
        {"name": "heading 0 rad, seq 0", "kind": "heading", "args": {"seq": 0, "heading": 0.0}},
        {"name": "heading pi/2, seq 7", "kind": "heading", "args": {"seq": 7, "heading": math.pi / 2}},
        {"name": "heading -2.5 rad, seq 255", "kind": "heading", "args": {"seq": 255, "heading": -2.5}},
        {"name": "gait defaults", "kind": "gait",
         "args": {"seq": 1, "alpha": math.radians(15), "beta": math.radians(75), "speed": 0.056, "law": "omni",
                  "stall_time": 3.0, "kick_duration": 2.0, "kick_angle": math.radians(45), "drift_gain": 1.0,
                  "steer_max": math.radians(20), "still_distance": 0.2, "dead_stalls": 0, "escape_kicks": 2,
                  "escape_gain": 1.0, "escape_angle": math.radians(90), "escape_duration": 4.0,
                  "escape_retract": 0.0}},
        {"name": "gait paper law, still_distance 0.5, seq 13", "kind": "gait",
         "args": {"seq": 13, "alpha": math.radians(20), "beta": math.radians(70), "speed": 0.028, "law": "paper",
                  "stall_time": 4.0, "kick_duration": 1.5, "kick_angle": math.radians(30), "drift_gain": 0.5,
                  "steer_max": math.radians(10), "still_distance": 0.5, "dead_stalls": 0, "escape_kicks": 0}},
        {"name": "gait dead_stalls 2, seq 17", "kind": "gait",
         "args": {"seq": 17, "alpha": math.radians(15), "beta": math.radians(75), "speed": 0.056, "law": "omni",
                  "stall_time": 3.0, "kick_duration": 2.0, "kick_angle": math.radians(45), "drift_gain": 1.0,
                  "steer_max": math.radians(20), "still_distance": 0.2, "dead_stalls": 2, "escape_kicks": 0}},
        {"name": "yaw align 0.05 rad, seq 4", "kind": "yaw_align", "args": {"seq": 4, "yaw": 0.05}},
        {"name": "stop, seq 2", "kind": "stop", "args": {"seq": 2}},
        {"name": "ping 'echinus', seq 3", "kind": "ping", "args": {"seq": 3, "payload_hex": b"echinus".hex()}},
        {"name": "gait escape after 3 kicks, 120 deg for 5 s, 1 s retracting, seq 22", "kind": "gait",
         "args": {"seq": 22, "alpha": math.radians(15), "beta": math.radians(75), "speed": 0.056, "law": "omni",
                  "stall_time": 3.0, "kick_duration": 2.0, "kick_angle": math.radians(45), "drift_gain": 1.0,
                  "steer_max": math.radians(20), "still_distance": 0.2, "dead_stalls": 0, "escape_kicks": 3,
                  "escape_gain": 0.5, "escape_angle": math.radians(120), "escape_duration": 5.0,
                  "escape_retract": 1.0}},
        {"name": "legs: leg 0 at full extend, leg 1 half retract, stream 1, seq 30", "kind": "legs",
         "args": {"seq": 30, "stream_seq": 1, "full_speed": 0.056,
                  "speeds": [0.056, -0.028, 0.0, 0.014, 0, 0, 0, 0, 0, 0, 0, -0.056]}},
        {"name": "legs: all stopped, stream 65535, seq 31", "kind": "legs",
         "args": {"seq": 31, "stream_seq": 65535, "full_speed": 0.056, "speeds": [0.0] * 12}},
    ]
    for f in frames:
        a = dict(f["args"])
        if f["kind"] == "heading":
            b = P.heading_frame(a["seq"], a["heading"])
        elif f["kind"] == "gait":
            b = P.gait_frame(**a)
        elif f["kind"] == "stop":
            b = P.stop_frame(a["seq"])
        elif f["kind"] == "legs":
            b = P.legs_frame(**a)
        elif f["kind"] == "yaw_align":
            b = P.yaw_align_frame(a["seq"], a["yaw"])
        else:
            b = P.ping_frame(a["seq"], bytes.fromhex(a["payload_hex"]))
        f["hex"] = b.hex()
    def ack(seq: int, msg: int, code: int) -> str:
        return P.encode_frame(P.MSG_ACK, seq, bytes((msg, code))).hex()

    def payload(frame: dict[str, Any]) -> bytes:  # a frame's payload: after the 5-byte header, before the CRC
        return bytes.fromhex(frame["hex"])[5:-2]

    def older_gait(seq: int, frame: dict[str, Any], length: int) -> str:  # an older version's shorter GAIT
        return P.encode_frame(P.MSG_GAIT, seq, payload(frame)[:length] + b"\x01").hex()

    def gait_with_float(seq: int, frame: dict[str, Any], offset: int, value: float) -> str:
        p = payload(frame)
        return P.encode_frame(P.MSG_GAIT, seq, p[:offset] + struct.pack("<f", value) + p[offset + 4:]).hex()

    exchanges = [
        {"name": "ping echoes payload and seq, then the protocol version", "request": P.ping_frame(3, b"echinus").hex(),
         "reply": P.encode_frame(P.MSG_PONG, 3, b"echinus" + bytes((P.PROTOCOL_VERSION,))).hex()},
        {"name": "empty ping: the protocol version", "request": P.ping_frame(200).hex(),
         "reply": P.encode_frame(P.MSG_PONG, 200, bytes((P.PROTOCOL_VERSION,))).hex()},
        {"name": "legs short payload", "request": P.encode_frame(P.MSG_LEGS, 32, b"\x00" * 24).hex(),
         "reply": ack(32, P.MSG_LEGS, P.ACK_BAD_LENGTH)},
        {"name": "legs speed -32768 refused",
         "request": P.encode_frame(P.MSG_LEGS, 33, struct.pack("<H12h", 1, *([0] * 11 + [-32768]))).hex(),
         "reply": ack(33, P.MSG_LEGS, P.ACK_BAD_VALUE)},
        {"name": "gait defaults accepted", "request": frames[3]["hex"],
         "reply": ack(1, P.MSG_GAIT, P.ACK_OK)},
        {"name": "gait alpha > beta refused", "request": P.gait_frame(9, 1.0, 0.5, 0.056).hex(),
         "reply": ack(9, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait too fast refused", "request": P.gait_frame(10, 0.26, 1.3, 0.1).hex(),
         "reply": ack(10, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait short payload", "request": P.encode_frame(P.MSG_GAIT, 11, b"\x00" * 12).hex(),
         "reply": ack(11, P.MSG_GAIT, P.ACK_BAD_LENGTH)},
        {"name": "gait of protocol version 2 (37 bytes, no dead_stalls) refused",
         "request": older_gait(18, frames[3], 36),
         "reply": ack(18, P.MSG_GAIT, P.ACK_BAD_LENGTH)},
        {"name": "gait dead_stalls 2 accepted", "request": frames[5]["hex"],
         "reply": ack(17, P.MSG_GAIT, P.ACK_OK)},
        {"name": "gait dead_stalls 1.5 refused",
         "request": gait_with_float(19, frames[5], 36, 1.5),
         "reply": ack(19, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait of protocol version 3 (41 bytes, no escape) refused",
         "request": older_gait(23, frames[3], 40),
         "reply": ack(23, P.MSG_GAIT, P.ACK_BAD_LENGTH)},
        {"name": "gait escape accepted", "request": frames[9]["hex"],
         "reply": ack(22, P.MSG_GAIT, P.ACK_OK)},
        {"name": "gait escape_kicks 1.5 refused",
         "request": gait_with_float(24, frames[9], 40, 1.5),
         "reply": ack(24, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait escape_gain 5 refused (Q3.12 range)",
         "request": P.gait_frame(25, 0.26, 1.3, 0.056, escape_gain=5.0).hex(),
         "reply": ack(25, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait escape_duration 8 s refused (Q3.12 range)",
         "request": P.gait_frame(26, 0.26, 1.3, 0.056, escape_duration=8.0).hex(),
         "reply": ack(26, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait escape_retract longer than the escape refused",
         "request": P.gait_frame(27, 0.26, 1.3, 0.056, escape_duration=3.0, escape_retract=3.5).hex(),
         "reply": ack(27, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait escape off (escape_kicks 0) with bad escape values accepted",
         "request": P.gait_frame(28, 0.26, 1.3, 0.056, escape_kicks=0, escape_duration=3.0, escape_retract=3.5).hex(),
         "reply": ack(28, P.MSG_GAIT, P.ACK_OK)},
        {"name": "yaw align accepted", "request": frames[6]["hex"],
         "reply": ack(4, P.MSG_YAW_ALIGN, P.ACK_OK)},
        {"name": "yaw align 4 rad refused",
         "request": P.encode_frame(P.MSG_YAW_ALIGN, 20, struct.pack("<f", 4.0)).hex(),
         "reply": ack(20, P.MSG_YAW_ALIGN, P.ACK_BAD_VALUE)},
        {"name": "yaw align short payload",
         "request": P.encode_frame(P.MSG_YAW_ALIGN, 21, b"\x00\x00").hex(),
         "reply": ack(21, P.MSG_YAW_ALIGN, P.ACK_BAD_LENGTH)},
        {"name": "gait of protocol version 1 (33 bytes, no still_distance) refused",
         "request": older_gait(14, frames[3], 32),
         "reply": ack(14, P.MSG_GAIT, P.ACK_BAD_LENGTH)},
        {"name": "gait still_distance 0.5 accepted", "request": frames[4]["hex"],
         "reply": ack(13, P.MSG_GAIT, P.ACK_OK)},
        {"name": "gait still_distance 0 refused",
         "request": P.gait_frame(15, 0.26, 1.3, 0.056, still_distance=0.0).hex(),
         "reply": ack(15, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "gait still_distance 2.5 refused (Q3.12 range)",
         "request": P.gait_frame(16, 0.26, 1.3, 0.056, still_distance=2.5).hex(),
         "reply": ack(16, P.MSG_GAIT, P.ACK_BAD_VALUE)},
        {"name": "stop acknowledged", "request": P.stop_frame(2).hex(),
         "reply": ack(2, P.MSG_STOP, P.ACK_OK)},
        {"name": "unknown type", "request": P.encode_frame(0x33, 12, b"\x01\x02").hex(),
         "reply": ack(12, 0x33, P.ACK_UNKNOWN_TYPE)},
    ]
    tel = P.Telemetry(seq=5, time_ms=123456, faults=P.FAULT_HOST_SILENT, mode=P.MODE_FAILSAFE, last_seq=42,
                      attitude=np.array([32767, 0, 0, 0]) / 32767.0, heading=1.5708,
                      duty=np.array([1, -1, 0, 1, -1, 0, 1, -1, 0, 1, -1, 0.5]),
                      leg_extension=np.array([0.0, 0.2, np.nan, 0.1, 0.0, 0.2, 0.0, 0.2, 0.0, 0.2, 0.0, 0.2]),
                      imu_good=1000, imu_bad=3, host_bad=1, dead_legs=(1 << 2) | (1 << 11), legs_seq=513,
                      legs_stale=2)
    telemetry = [{"name": "failsafe example", "hex": P.encode_frame(P.MSG_TELEMETRY, 5, P.encode_telemetry(tel)).hex(),
                  "fields": tel.to_dict()}]
    wit = [
        {"name": "quaternion identity", "kind": "quat", "q": [1.0, 0.0, 0.0, 0.0],
         "hex": W.wit_quaternion_packet([1, 0, 0, 0]).hex()},
        {"name": "quaternion 90 deg about z", "kind": "quat", "q": [math.sqrt(0.5), 0, 0, math.sqrt(0.5)],
         "hex": W.wit_quaternion_packet([math.sqrt(0.5), 0, 0, math.sqrt(0.5)]).hex()},
        {"name": "angles roll 10 pitch -20 yaw 170 deg", "kind": "angle",
         "rpy_deg": [10.0, -20.0, 170.0],
         "hex": W.wit_angle_packet(math.radians(10), math.radians(-20), math.radians(170)).hex()},
    ]
    out = {"doc": "docs/protocol.md; regenerate with tests/vectors/generate.py", "protocol_version": P.PROTOCOL_VERSION,
           "crc16": [{"data_hex": b"123456789".hex(), "crc": 0x29B1}, {"data_hex": "", "crc": 0xFFFF}],
           "frames": frames, "exchanges": exchanges, "telemetry": telemetry, "wit": wit}
    path = path or pathlib.Path(__file__).with_name("protocol.json")
    write_text(path, json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description="regenerate the protocol vectors")
    ap.add_argument("--out", type=pathlib.Path, default=None, help="write here instead of tests/vectors/protocol.json")
    main(ap.parse_args().out)
