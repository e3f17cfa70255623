"""Who may steer the robot (issue 13): the UDP position source on loopback only, bounded loops."""

from __future__ import annotations

import hashlib
import hmac
import socket
import time
from pathlib import Path

import pytest

from echinus.cli import build_parser
from echinus.hw import sources
from echinus.model.robot import RobotSpec


def _send(src: sources.UdpSource, *msgs: bytes) -> tuple[float, float, float] | None:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        for m in msgs:
            tx.sendto(m, src.address)
    finally:
        tx.close()
    out = None
    total = len(msgs)
    for _ in range(100):  # at most 1 s for loopback delivery
        r = src.poll()
        out = r if r is not None else out
        if src.received + src.rejected >= total:
            break
        time.sleep(0.01)
    return out


def test_binds_localhost_by_default() -> None:
    src = sources.UdpSource(port=0)
    try:
        assert src.address[0] == "127.0.0.1"
    finally:
        src.close()


def test_only_named_senders_are_accepted() -> None:
    src = sources.UdpSource("127.0.0.1", 0, allow_from=["10.1.2.3"])
    try:
        assert _send(src, b"0,1,2") is None
        assert src.dropped["sender"] == 1 and src.received == 0
    finally:
        src.close()
    src = sources.UdpSource("127.0.0.1", 0, allow_from=["127.0.0.0/8"])
    try:
        assert _send(src, b"0,1,2") == (0.0, 1.0, 2.0)
    finally:
        src.close()


def test_hmac_authenticated_datagrams() -> None:
    key = b"lab secret"

    def sign(body: bytes, k: bytes = key) -> bytes:
        return body + b"," + hmac.new(k, body, hashlib.sha256).hexdigest().encode()

    src = sources.UdpSource("127.0.0.1", 0, key=key)
    try:
        got = _send(src, sign(b"0,1,2"), b"0.1,5,5", sign(b"0.2,9,9", b"other key"), sign(b"0.3,1.01,2"))
        assert got == (0.3, 1.01, 2.0)
        assert src.received == 2 and src.dropped["auth"] == 2
    finally:
        src.close()


def test_fixes_back_in_time_or_too_fast_are_dropped() -> None:
    vmax = sources.max_roll_speed(RobotSpec.paper12())
    src = sources.UdpSource("127.0.0.1", 0, max_speed=vmax, jump_tolerance=0.05)
    try:
        far = 1.0 * vmax + 0.05 + 0.5  # 0.5 m beyond what 1 s of rolling (plus noise) allows
        got = _send(src, b"1,0,0", b"0.5,0,0", b"1,0.01,0", f"2,{far},0".encode(), b"2,0.2,0", b"3,0.3,0")
        assert got == (3.0, 0.3, 0.0)
        # 0.5 and 1 are not after the accepted t = 1 (a replay); the first fix at t = 2 is further than
        # vmax x 1 s + tolerance (a jump), so the second at t = 2 is still new.
        assert src.dropped == {"sender": 0, "auth": 0, "malformed": 0, "back_in_time": 2, "jump": 1}
        assert src.received == 3
    finally:
        src.close()


def test_robot_command_line_flags(tmp_path: Path) -> None:
    from echinus.cli.robot import _udp_source
    from echinus.util.validation import ConfigError

    p = build_parser()
    args = p.parse_args(["robot", "--port", "x", "--position-source", "udp:0", "--allow-from", "127.0.0.1"])
    src = _udp_source(args, "0")
    try:
        assert src.address[0] == "127.0.0.1" and src.allow is not None and src.max_speed is not None
    finally:
        src.close()
    args = p.parse_args(["robot", "--port", "x", "--position-source", "udp:0", "--udp-key-file",
                         str(tmp_path / "missing")])
    with pytest.raises(ConfigError, match="--udp-key-file .*no such file"):
        _udp_source(args, "0")
    args = p.parse_args(["robot", "--port", "x", "--position-source", "udp:0", "--allow-from", "not-an-ip"])
    with pytest.raises(ConfigError, match="--allow-from"):
        _udp_source(args, "0")
