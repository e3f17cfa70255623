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

import csv
import io
import math
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray


class PositionSource(Protocol):
    def poll(self) -> tuple[float, float, float] | None: ...

    def close(self) -> None: ...


# ------------------------------------------------------------------------------------- sources
def _parse_row(row: list[str]) -> tuple[float, float, float] | None:
    try:
        t, x, y = (float(c) for c in row[:3])
    except (ValueError, IndexError):
        return None  # a header or a broken line
    if not all(math.isfinite(v) for v in (t, x, y)):
        return None
    return t, x, y


class CsvSource:
    """(t, x, y) rows [s, m, m] from a CSV file or text stream (a header line is skipped).

    realtime=True: a row is returned once the wall clock since the first poll reaches its t - t_first
    (a recorded feed replayed); False: one row per poll. follow=True: keep reading as the file grows
    (a tracker writing it live); poll() returns None while no new row is there. ``clock`` [s]: the
    wall clock of the replay (a fake one in tests)."""

    def __init__(self, source: str | os.PathLike[str] | io.TextIOBase, realtime: bool = True,
                 follow: bool = False, clock: Callable[[], float] = time.monotonic) -> None:
        self._f: Any = open(source, newline="") if isinstance(source, (str, os.PathLike)) else source  # noqa: SIM115
        self._own = isinstance(source, (str, os.PathLike))
        self.realtime, self.follow, self.clock = realtime, follow, clock
        self._t0: float | None = None
        self._wall0 = 0.0
        self._next: tuple[float, float, float] | None = None
        self._buf = ""

    def _read_row(self) -> tuple[float, float, float] | None:
        while True:
            line = self._f.readline()
            if not line:
                return None
            if not line.endswith("\n") and self.follow:
                self._buf += line  # half a line: wait for the rest
                return None
            line, self._buf = self._buf + line, ""
            row = next(csv.reader([line]), [])
            r = _parse_row(row)
            if r is not None:
                return r

    def poll(self) -> tuple[float, float, float] | None:
        if self._next is None:
            self._next = self._read_row()
            if self._next is None:
                return None
        if self._t0 is None:
            self._t0, self._wall0 = self._next[0], self.clock()
        if self.realtime and self.clock() - self._wall0 < self._next[0] - self._t0:
            return None
        out, self._next = self._next, None
        return out

    def close(self) -> None:
        if self._own:
            self._f.close()


class UdpSource:
    """(t, x, y) from UDP datagrams ``b"t,x,y"`` (text) on ``host:port``; poll() returns the newest
    sample received since the last call. ``port=0`` picks a free port (see ``address``)."""

    def __init__(self, host: str = "0.0.0.0", port: int = 5005) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.received = 0
        self.rejected = 0

    def poll(self) -> tuple[float, float, float] | None:
        out = None
        while True:
            try:
                data = self.sock.recv(512)
            except (BlockingIOError, InterruptedError):
                return out
            r = _parse_row(data.decode("ascii", "replace").strip().split(","))
            if r is None:
                self.rejected += 1
            else:
                self.received += 1
                out = r

    def close(self) -> None:
        self.sock.close()


def _cv2() -> Any:
    try:
        import cv2
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise ImportError("the ArUco tracker needs OpenCV: pip install opencv-python-headless") from e
    if not hasattr(cv2, "aruco"):  # pragma: no cover
        raise ImportError("this OpenCV has no aruco module: pip install opencv-python-headless>=4.7")
    return cv2


@dataclass
class ArucoTracker:
    """Position of an ArUco marker on the robot from one calibrated overhead camera.

    camera_matrix (3, 3) and dist_coeffs: the camera's intrinsics (cv2.calibrateCamera);
    world_from_camera: (R (3, 3), t (3,)) with p_world = R p_camera + t (world z up, floor z = 0);
    marker_length [m]: the printed marker's side; marker_id: which marker; dictionary: a cv2.aruco name;
    marker_height [m]: height of the marker above the robot's centre when no attitude is given (the
    centre is taken straight below the marker); marker_offset (3,) [m]: the marker's position in the
    body frame, used with the attitude (w, x, y, z) from telemetry: centre = marker - R(q) offset (the
    robot rolls, so a marker on its body moves around the centre). locate(image, attitude=None) ->
    (x, y, yaw) [m, m, rad] or None. The marker's own tilt from solvePnP is not used for the offset: for a
    small marker seen from above it is ambiguous (IPPE's two solutions), its position is not.
    """

    camera_matrix: NDArray[np.float64]
    dist_coeffs: NDArray[np.float64] = field(default_factory=lambda: np.zeros(5))
    world_from_camera: tuple[NDArray[np.float64], NDArray[np.float64]] = field(
        default_factory=lambda: (np.diag([1.0, -1.0, -1.0]), np.array([0.0, 0.0, 2.0])))
    marker_length: float = 0.1
    marker_id: int = 0
    dictionary: str = "DICT_4X4_50"
    marker_height: float = 0.0
    marker_offset: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        cv2 = _cv2()
        self._dict = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(self._dict, params)
        h = 0.5 * self.marker_length
        # corner order of cv2.aruco: top-left, top-right, bottom-right, bottom-left (marker frame x right, y up)
        self._obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], dtype=np.float64)
        self.camera_matrix = np.asarray(self.camera_matrix, dtype=np.float64)
        self.dist_coeffs = np.asarray(self.dist_coeffs, dtype=np.float64)

    def marker_image(self, pixels: int = 200) -> NDArray[np.uint8]:
        """The marker to print (pixels x pixels, no border)."""
        cv2 = _cv2()
        return cv2.aruco.generateImageMarker(self._dict, self.marker_id, pixels)

    def pose(self, image: NDArray[np.uint8]) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """(R, t) of the marker in the camera frame, or None when the marker is not seen."""
        cv2 = _cv2()
        gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        corners, ids, _ = self._detector.detectMarkers(gray)
        if ids is None:
            return None
        for c, i in zip(corners, ids.ravel(), strict=True):
            if int(i) != self.marker_id:
                continue
            ok, rvec, tvec = cv2.solvePnP(self._obj, c.reshape(4, 2).astype(np.float64), self.camera_matrix,
                                          self.dist_coeffs, flags=cv2.SOLVEPNP_IPPE_SQUARE)
            if not ok:
                return None
            r, _ = cv2.Rodrigues(rvec)
            return np.asarray(r), np.asarray(tvec).ravel()
        return None

    def locate(self, image: NDArray[np.uint8], attitude: Any = None) -> tuple[float, float, float] | None:
        """(x, y, yaw) of the robot's centre in the world [m, m, rad], or None."""
        p = self.pose(image)
        if p is None:
            return None
        rc, tc = p
        rw, tw = np.asarray(self.world_from_camera[0], dtype=np.float64), np.asarray(self.world_from_camera[1])
        r = rw @ rc  # marker -> world
        marker = rw @ tc + tw
        if attitude is not None and self.marker_offset is not None:
            from echinus.util.quat import quat_to_matrix

            centre = marker - quat_to_matrix(np.asarray(attitude, dtype=np.float64)) @ np.asarray(self.marker_offset)
        else:
            centre = marker - np.array([0.0, 0.0, self.marker_height])
        yaw = math.atan2(r[1, 0], r[0, 0])
        return float(centre[0]), float(centre[1]), yaw


class ArucoSource:
    """A position source from a camera: ``capture`` is a cv2.VideoCapture, a device index or file name,
    or any callable returning a frame (or None); ``tracker`` an ArucoTracker. poll() grabs one frame and
    returns (t, x, y) with t the wall-clock time since the source opened, or None if the marker is
    not in it."""

    def __init__(self, capture: Any, tracker: ArucoTracker) -> None:
        self.tracker = tracker
        if callable(capture) and not hasattr(capture, "read"):
            self._grab = capture
            self._cap = None
        else:
            cv2 = _cv2()
            self._cap = cv2.VideoCapture(capture) if isinstance(capture, (int, str)) else capture
            self._grab = lambda: (lambda ok_f: ok_f[1] if ok_f[0] else None)(self._cap.read())
        self._t0 = time.monotonic()
        self.frames = 0
        self.misses = 0

    def poll(self) -> tuple[float, float, float] | None:
        frame = self._grab()
        if frame is None:
            return None
        self.frames += 1
        r = self.tracker.locate(frame)
        if r is None:
            self.misses += 1
            return None
        return time.monotonic() - self._t0, r[0], r[1]

    def close(self) -> None:
        if self._cap is not None and hasattr(self._cap, "release"):
            self._cap.release()


def tracker_from_toml(file: str | os.PathLike[str]) -> ArucoTracker:
    """An ArucoTracker from a calibration TOML ``[camera]`` table: camera_matrix (3x3), dist_coeffs,
    world_R (3x3) and world_t (3,) [m] (p_world = R p_camera + t), marker_length [m], marker_id,
    dictionary, marker_height [m]."""
    import pathlib
    import tomllib

    from echinus.util import validation as v

    p = pathlib.Path(file)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8")).get("camera", {})
    except FileNotFoundError:
        raise v.ConfigError(f"{p}: no such camera calibration file") from None
    except tomllib.TOMLDecodeError as e:
        raise v.ConfigError(f"{p}: not valid TOML: {e}") from None
    v.known_keys(data, {"camera_matrix", "dist_coeffs", "world_R", "world_t", "marker_length", "marker_id",
                        "dictionary", "marker_height"}, "camera", str(p))
    if "camera_matrix" not in data:
        raise v.ConfigError(f"{p}: camera.camera_matrix (3x3) is required")
    kw: dict[str, Any] = {"camera_matrix": np.asarray(data["camera_matrix"], dtype=np.float64)}
    if "dist_coeffs" in data:
        kw["dist_coeffs"] = np.asarray(data["dist_coeffs"], dtype=np.float64)
    if "world_R" in data or "world_t" in data:
        kw["world_from_camera"] = (np.asarray(data.get("world_R", np.eye(3)), dtype=np.float64),
                                   np.asarray(data.get("world_t", np.zeros(3)), dtype=np.float64))
    for k in ("marker_length", "marker_height"):
        if k in data:
            kw[k] = v.finite(data[k], f"camera.{k}", str(p))
    if "marker_id" in data:
        kw["marker_id"] = int(data["marker_id"])
    if "dictionary" in data:
        kw["dictionary"] = str(data["dictionary"])
    return ArucoTracker(**kw)
