"""echinus.hw.bridge and echinus.hw.sources: position sources (CSV, UDP, ArUco on rendered images with a
known marker pose) and the host bridge end to end against the SIL firmware through a pseudo-terminal
(pyserial). Skips with the reason when OpenCV, pyserial, avr-gcc or libsimavr is missing."""

from __future__ import annotations

import importlib.util
import io
import math
import pathlib
import select
import socket
import time

import numpy as np
import pytest

from echinus.hw import bridge, sources
from echinus.hw import wire as P

ROOT = pathlib.Path(__file__).resolve().parents[1]
needs_cv2 = pytest.mark.skipif(importlib.util.find_spec("cv2") is None,
                               reason="OpenCV not installed (pip install opencv-python-headless)")


def test_csv_source_rows_header_and_follow(tmp_path: pathlib.Path) -> None:
    src = sources.CsvSource(io.StringIO("t,x,y\n0.0,0.1,0.2\nbroken\n0.1,0.15,0.2\n"), realtime=False)
    assert src.poll() == (0.0, 0.1, 0.2)
    assert src.poll() == (0.1, 0.15, 0.2)
    assert src.poll() is None
    f = tmp_path / "feed.csv"
    f.write_text("t,x,y\n0,1,2\n")
    live = sources.CsvSource(f, realtime=False, follow=True)
    assert live.poll() == (0.0, 1.0, 2.0)
    assert live.poll() is None
    with open(f, "a") as fh:
        fh.write("0.5,1.5,")
        fh.flush()
        assert live.poll() is None  # half a line
        fh.write("2.5\n")
    assert live.poll() == (0.5, 1.5, 2.5)
    live.close()


def test_csv_source_realtime_replay() -> None:
    now = [1000.0]  # a fake wall clock [s]: the replay's timing without sleeping (binary-exact steps)
    src = sources.CsvSource(io.StringIO("2.0,0,0\n2.25,1,1\n2.5,2,2\n"), realtime=True, clock=lambda: now[0])
    assert src.poll() == (2.0, 0.0, 0.0)
    now[0] = 1000.2499
    assert src.poll() is None  # not yet 0.25 s after the first poll
    now[0] = 1000.25
    assert src.poll() == (2.25, 1.0, 1.0)
    now[0] = 1001.0  # late: the rows come one per poll, none skipped
    assert src.poll() == (2.5, 2.0, 2.0)
    assert src.poll() is None


def test_udp_source_newest_and_rejects() -> None:
    src = sources.UdpSource("127.0.0.1", 0)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for msg in (b"0.0,1.0,2.0", b"nonsense", b"0.1,1.1,2.1\n"):
        tx.sendto(msg, src.address)
    # Explicit polls until all three datagrams are in (each after select says one is there): however
    # they were batched, the last sample returned is the newest and none comes twice.
    got = []
    for _ in range(3):
        if src.received + src.rejected == 3:
            break
        assert select.select([src.sock], [], [], 10.0)[0], "no datagram within 10 s"
        got.append(src.poll())
    samples = [g for g in got if g is not None]
    assert samples[-1] == (0.1, 1.1, 2.1) and samples in ([(0.1, 1.1, 2.1)], [(0.0, 1.0, 2.0), (0.1, 1.1, 2.1)])
    assert src.received == 2 and src.rejected == 1
    assert src.poll() is None
    tx.close()
    src.close()


def render_marker(tracker: sources.ArucoTracker, x: float, y: float, z: float, yaw: float,
                  size: tuple[int, int] = (640, 480)) -> np.ndarray:
    """An overhead camera image of the tracker's marker lying face up at world (x, y, z) with yaw: the
    marker's corners projected with the pinhole model, the marker image warped onto them."""
    import cv2

    h = 0.5 * tracker.marker_length
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    c, s = math.cos(yaw), math.sin(yaw)
    rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    world = obj @ rz.T + np.array([x, y, z])
    rw, tw = tracker.world_from_camera
    cam = (world - tw) @ rw  # R^T (p - t) for each row
    px = (cam @ tracker.camera_matrix.T)[:, :2] / cam[:, 2:3]
    m = tracker.marker_image(240)
    sz = m.shape[0]
    src = np.array([[-0.5, -0.5], [sz - 0.5, -0.5], [sz - 0.5, sz - 0.5], [-0.5, sz - 0.5]], dtype=np.float32)
    hmat = cv2.getPerspectiveTransform(src, px.astype(np.float32))
    img = cv2.warpPerspective(m, hmat, size, flags=cv2.INTER_LINEAR, borderValue=255)
    return np.asarray(img)


@needs_cv2
@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.35, -0.2, 0.6), (-0.4, 0.25, -2.2), (0.1, 0.2, 3.0)])
def test_aruco_tracker_recovers_a_known_pose(pose: tuple[float, float, float]) -> None:
    k = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    cam = (np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 2.0]))  # 2 m above the floor, looking down
    tr = sources.ArucoTracker(k, world_from_camera=cam, marker_length=0.1, marker_height=0.3)
    x, y, yaw = pose
    img = render_marker(tr, x, y, 0.3 + 0.3, yaw)  # marker 0.3 m above a centre at z = 0.3
    got = tr.locate(img)
    assert got is not None
    assert math.hypot(got[0] - x, got[1] - y) < 0.005  # [m]
    assert abs(math.remainder(got[2] - yaw, 2 * math.pi)) < math.radians(1.0)


@needs_cv2
def test_aruco_tracker_other_marker_or_none() -> None:
    k = np.array([[800.0, 0, 320], [0, 800.0, 240], [0, 0, 1]])
    tr = sources.ArucoTracker(k, marker_id=0)
    other = sources.ArucoTracker(k, marker_id=7)
    img = render_marker(other, 0.1, 0.1, 0.0, 0.3)
    assert tr.locate(img) is None and other.locate(img) is not None
    assert tr.locate(np.full((480, 640), 255, np.uint8)) is None
    src = sources.ArucoSource(lambda: img, other)
    s = src.poll()
    assert s is not None and abs(s[1] - 0.1) < 0.005 and src.frames == 1


def test_bridge_end_to_end_against_sil_through_a_pty(pty_firmware: tuple[pathlib.Path, pathlib.Path]) -> None:
    from echinus.control.routes import Route
    from echinus.hw import firmware as fwm
    from echinus.hw import sil

    elf, lib = pty_firmware
    feed = sources.UdpSource("127.0.0.1", 0)
    with sil.PtyRobot(udp_target=feed.address, firmware=fwm.Firmware(elf, lib), seed=2) as robot:
        wall_end = time.monotonic() + 120.0

        def sim_clock() -> float:
            # The bridge runs on the robot's simulated time: 3 s of robot however loaded the host is.
            assert robot.error is None and time.monotonic() < wall_end, robot.error
            return robot.time

        res = bridge.run_robot(robot.port, Route.line(2.0), feed, timeout=3.0, clock=sim_clock)
        t_stop = robot.time
        legs = np.ones(1)
        while np.any(legs != 0) and sim_clock() < t_stop + 0.5:  # the final STOP arrives and is obeyed
            with robot._lock:
                legs = robot.firmware.legs()
        assert robot.error is None
        x0, x1 = robot.positions[0][1], robot.positions[-1][1]
    feed.close()
    assert res.gait_ack == P.ACK_OK and res.bad_frames == 0
    assert len(res.position) > 30 and len(res.telemetry) > 100  # ~30 Hz positions, 100 Hz telemetry
    modes = [t["mode"] for t in res.telemetry]
    assert modes.count("run") > 0.8 * len(modes)
    assert not any("host_silent" in t["faults"] for t in res.telemetry if t["mode"] == "run")
    assert x1 - x0 > 0.05  # [m] moved forward along the line in 3 s
    assert np.all(legs == 0)  # run_robot's STOP
