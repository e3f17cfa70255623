"""Position sources for the bridge to a real robot (echinus.hw.bridge): anything with
``poll() -> (t, x, y) | None`` and ``close()``. ``CsvSource`` (rows t,x,y from a file), ``UdpSource``
(datagrams t,x,y), ``ArucoSource`` (an ArUco marker seen by one overhead camera; ``ArucoTracker``
does the geometry).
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
    if not all(math.isfinite(v) for v in (t, x, y)) or abs(t) > MAX_FIX_TIME or max(abs(x), abs(y)) > MAX_FIX_XY:
        return None  # a fix at t = 1e300 would make every later one "back in time"
    return t, x, y


MAX_FIX_TIME = 1e10  # [s] |t| of a fix at most (Unix time until the year 2286)


MAX_FIX_XY = 1e6  # [m] |x|, |y| of a fix at most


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


def max_roll_speed(spec: Any, g: float = 9.81) -> float:
    """[m/s] The fastest the robot's centre can plausibly move: its legs' extension speed plus a fall
    through the whole leg stroke, sqrt(2 g (L_max - L_min)) (a tip-over from full extension)."""
    return float(spec.leg_speed + math.sqrt(2.0 * g * max(spec.leg_length_max - spec.leg_length_min, 0.0)))


DROP_KINDS = ("sender", "auth", "malformed", "back_in_time", "jump")


class UdpSource:
    """(t, x, y) from UDP datagrams ``b"t,x,y"`` (text) on ``host:port``; poll() returns the newest
    sample accepted since the last call. ``port=0`` picks a free port (see ``address``).

    Who may steer the robot: the socket binds ``127.0.0.1`` unless another ``host`` is given;
    ``allow_from`` (addresses or networks, e.g. ``["10.0.0.7", "10.0.1.0/24"]``) accepts only those
    senders; with ``key`` (bytes) every datagram must be ``t,x,y,HEX`` where HEX is
    HMAC-SHA256(key, b"t,x,y") in hex. A fix whose t is not after the last accepted one, or that
    moves faster than ``max_speed`` [m/s] (plus ``jump_tolerance`` [m] of tracker noise) from it, is
    dropped. ``dropped`` counts each kind (DROP_KINDS); ``rejected`` is their total.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 5005, allow_from: Any = None, key: bytes | None = None,
                 max_speed: float | None = None, jump_tolerance: float = 0.05) -> None:
        import ipaddress

        try:
            self.allow = None if allow_from is None else [ipaddress.ip_network(str(a), strict=False)
                                                         for a in allow_from]
        except ValueError as e:
            raise ValueError(f"--allow-from: {e}") from None
        if key is not None and len(key) == 0:
            raise ValueError("the UDP key is empty")
        self.key = key
        self.max_speed = None if max_speed is None else float(max_speed)
        self.jump_tolerance = float(jump_tolerance)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.sock.setblocking(False)
        self.address: tuple[str, int] = self.sock.getsockname()
        self.received = 0
        self.dropped = dict.fromkeys(DROP_KINDS, 0)
        self._last: tuple[float, float, float] | None = None

    @property
    def rejected(self) -> int:
        return sum(self.dropped.values())

    def poll(self) -> tuple[float, float, float] | None:
        out = None
        while True:
            try:
                data, sender = self.sock.recvfrom(512)
            except (BlockingIOError, InterruptedError):
                return out
            kind, r = self._check(data, sender[0])
            if r is None:
                self.dropped[kind] += 1
            else:
                self.received += 1
                out = self._last = r

    def _check(self, data: bytes, sender: str) -> tuple[str, tuple[float, float, float] | None]:
        import hashlib
        import hmac
        import ipaddress

        if self.allow is not None and not any(ipaddress.ip_address(sender) in n for n in self.allow):
            return "sender", None
        text = data.decode("ascii", "replace").strip()
        if self.key is not None:
            body, _, mac = text.rpartition(",")
            want = hmac.new(self.key, body.encode("ascii", "replace"), hashlib.sha256).hexdigest()
            if not hmac.compare_digest(mac.lower(), want):
                return "auth", None
            text = body
        r = _parse_row(text.split(","))
        if r is None:
            return "malformed", None
        if self._last is not None:
            t0, x0, y0 = self._last
            if r[0] <= t0:
                return "back_in_time", None
            if self.max_speed is not None and math.hypot(r[1] - x0, r[2] - y0) > (
                    self.max_speed * (r[0] - t0) + self.jump_tolerance):
                return "jump", None
        return "", r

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

    from echinus.util import validation as v

    p = pathlib.Path(file)
    data = v.table(v.load_toml(p, "camera calibration file"), "camera", str(p))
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
