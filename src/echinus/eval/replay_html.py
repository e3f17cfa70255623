"""A self-contained interactive 3-D replay (``replay.html``): plotly.js plus the run, packed.

The page embeds plotly.js (so it opens offline in any browser) and one JSON block with the run and the
terrain; its script (``replay.js`` beside this module) decodes the arrays and draws the robot's body,
legs (extending and retracting), the centre's trail, the desired path and the terrain (planes and
slopes, boxes and boards, heightfields as meshes), with play/pause, a playback speed and a time slider.

Compact, with no visible loss (docs/formats.md, "replay.html"): frames are kept at ``FRAME_RATE`` per
simulated second (at most ``MAX_FRAMES``); positions, leg lengths and terrain vertices are integers
of ``LENGTH_UNIT`` (0.1 mm), quaternion components integers of 1/32767, all as base64 of little-endian
Int32/Int16 arrays. The trail of frame k is the first k positions of the same array, so the file grows
linearly with the frames (the old page stored a trail per frame: 63 MB for the default S run).
"""

from __future__ import annotations

import base64
import html as html_lib
import json
import math
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.model.terrain import Box, Heightfield, Plane, Terrain
from echinus.util.files import write_text
from echinus.util.validation import ConfigError

FORMAT = "echinus-replay/2"
FRAME_RATE = 25.0  # [1/s] frames kept per simulated second: smooth at 1x, legs move ~1 mm per frame
MAX_FRAMES = 20_000  # bounds the file (at most 1.9 MB of frames with 12 legs) for very long runs
LENGTH_UNIT = 1e-4  # [m] fixed-point step of positions, leg lengths and terrain vertices
QUAT_SCALE = 32767  # quaternion components in [-1, 1] as Int16 (angle step ~6e-5 rad)
TIME_UNIT = 1e-3  # [s] frame times as Int32 milliseconds
MAX_GRID = 200  # heightfield samples per side drawn (a finer grid is drawn at every k-th sample)


def frame_indices(time: NDArray[np.float64], rate: float = FRAME_RATE,
                  max_frames: int = MAX_FRAMES) -> NDArray[np.intp]:
    """Indices of the rows kept: for floor(duration * rate) + 1 (at most ``max_frames``) evenly spaced
    times from the first row's to the last's, the first row at or after each (so both ends are kept)."""
    n = len(time)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    t0, t1 = float(time[0]), float(time[-1])
    count = min(max_frames, int(math.floor((t1 - t0) * rate)) + 1)
    targets = t0 + (t1 - t0) * np.arange(count) / max(count - 1, 1) if count > 1 else np.array([t0])
    idx = np.searchsorted(time, targets - 1e-9, side="left").clip(0, n - 1)
    return np.unique(np.r_[idx, n - 1])


def _b64(a: NDArray[Any], dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _fixed(x: NDArray[np.float64], unit: float, name: str) -> NDArray[np.int32]:
    """Values as Int32 multiples of ``unit``; a clear error where they do not fit (or are not finite)."""
    q = np.rint(np.asarray(x, dtype=np.float64) / unit)
    if q.size and (not np.all(np.isfinite(q)) or np.abs(q).max() >= 2**31 - 1):
        raise ValueError(f"replay: {name} has values that are not finite or beyond +-{(2**31 - 1) * unit:g} m")
    return q.astype(np.int32)


def decode(payload: dict[str, Any], key: str, dtype: str) -> NDArray[Any]:
    """The inverse of the page's packing, for tests and tools: an array of ``payload[key]``."""
    return np.frombuffer(base64.b64decode(payload[key]), dtype=dtype)


def _box_corners(b: Box) -> NDArray[np.float64]:
    """(8, 3) corners, indexed (sx, sy, sz) -> 4 sx + 2 sy + sz (the page's triangle table uses it)."""
    h = b.half_extents
    c = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    out: NDArray[np.float64] = c @ b.rotation().T + b.center
    return out


def _plane_quad(p: Plane, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """(4, 3) corners of the plane's patch over the view box [lo, hi] (the page clips to the box)."""
    n, d = p.normal, float(p.offset)
    if abs(n[2]) > 1e-3:
        xy = [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]
        return np.array([[x, y, (d - n[0] * x - n[1] * y) / n[2]] for x, y in xy])
    # A vertical wall: a strip along the plane's horizontal direction, across the view.
    m = float(np.hypot(n[0], n[1]))
    p0, u = d / m * n[:2] / m, np.array([-n[1], n[0]]) / m
    s = float(np.linalg.norm(hi[:2] - lo[:2]))
    a, b = p0 - s * u, p0 + s * u
    return np.array([[a[0], a[1], lo[2]], [b[0], b[1], lo[2]], [b[0], b[1], hi[2]], [a[0], a[1], hi[2]]])


def _terrain_payload(terrain: Terrain | None, lo: NDArray[np.float64], hi: NDArray[np.float64]) -> dict[str, Any]:
    prims = terrain.primitives if terrain is not None else ()
    boxes = [_box_corners(p) for p in prims if isinstance(p, Box)]
    planes = [_plane_quad(p, lo, hi) for p in prims if isinstance(p, Plane)]
    fields = []
    for p in (p for p in prims if isinstance(p, Heightfield)):
        step = max(1, math.ceil(max(p.heights.shape) / MAX_GRID))
        ii = np.unique(np.r_[np.arange(0, p.heights.shape[0], step), p.heights.shape[0] - 1])
        jj = np.unique(np.r_[np.arange(0, p.heights.shape[1], step), p.heights.shape[1] - 1])
        fields.append({
            "x": _b64(_fixed(p.origin[0] + p.cell_size * ii, LENGTH_UNIT, "heightfield x"), "<i4"),
            "y": _b64(_fixed(p.origin[1] + p.cell_size * jj, LENGTH_UNIT, "heightfield y"), "<i4"),
            "z": _b64(_fixed(p.heights[np.ix_(ii, jj)], LENGTH_UNIT, "heightfield heights"), "<i4"),
            "nx": len(ii), "ny": len(jj),
        })
    return {
        "boxes": len(boxes),
        "box_corners": _b64(_fixed(np.array(boxes).reshape(-1, 3), LENGTH_UNIT, "box corners"), "<i4"),
        "planes": len(planes),
        "plane_corners": _b64(_fixed(np.array(planes).reshape(-1, 3), LENGTH_UNIT, "plane corners"), "<i4"),
        "heightfields": fields,
    }


def _view(spec: RobotSpec, position: NDArray[np.float64], path_xy: NDArray[np.float64] | None,
          terrain: Terrain | None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The scene box: the run and the path with a leg's reach around them (square in x, y); the
    terrain beyond it is clipped by the page."""
    reach = spec.leg_length_max
    pts = position if path_xy is None or not len(path_xy) else np.vstack(
        [position, np.c_[path_xy, np.full(len(path_xy), position[:, 2].mean())]])
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    span = float(np.max(hi[:2] - lo[:2]))
    mid = 0.5 * (lo[:2] + hi[:2])
    lo[:2], hi[:2] = mid - span / 2, mid + span / 2
    return lo, hi


def _ground_z(terrain: Terrain | None, xy: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64]:
    """Top-surface height [m] at each of (M, 2) points, by bisection on the signed distance of the
    vertical through it, to 0.1 mm (``lo`` where nothing is below ``hi``): the path lies on the ground."""
    a, b = np.full(len(xy), lo), np.full(len(xy), hi)
    if terrain is None or not len(terrain) or not len(xy):
        return np.zeros(len(xy))
    while np.max(b - a) > 1e-4:
        m = 0.5 * (a + b)
        above = terrain.signed_distance(np.c_[xy, m])[0] > 0
        b, a = np.where(above, m, b), np.where(above, a, m)
    return b


def replay_payload(
    spec: RobotSpec,
    time: NDArray[np.float64],
    position: NDArray[np.float64],
    orientation: NDArray[np.float64],
    leg_lengths: NDArray[np.float64],
    path_xy: NDArray[np.float64] | None = None,
    terrain: Terrain | None = None,
    title: str = "echinus replay",
) -> dict[str, Any]:
    """The JSON-able data block of the page (format ``FORMAT``, docs/formats.md)."""
    time = np.asarray(time, dtype=np.float64)
    if len(time) == 0:
        raise ConfigError(f"{title or 'replay'}: no samples to replay (0 rows)")
    position = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    orientation = np.asarray(orientation, dtype=np.float64).reshape(-1, 4)
    leg_lengths = np.asarray(leg_lengths, dtype=np.float64).reshape(len(time), -1)
    if not (len(time) == len(position) == len(orientation) == len(leg_lengths)):
        raise ConfigError(f"replay: time, position, orientation and leg_lengths need the same number (>= 1) of "
                         f"rows; got {len(time)}, {len(position)}, {len(orientation)}, {len(leg_lengths)}")
    if leg_lengths.shape[1] != spec.n_legs:
        raise ValueError(f"replay: leg_lengths has {leg_lengths.shape[1]} columns; the robot has {spec.n_legs} legs")
    idx = frame_indices(time)
    q = orientation[idx] / np.linalg.norm(orientation[idx], axis=1, keepdims=True)
    if not np.all(np.isfinite(q)):
        raise ValueError("replay: orientation has rows that are not finite unit quaternions (w, x, y, z)")
    lo, hi = _view(spec, position, path_xy, terrain)
    span = hi - lo
    pxy = np.zeros((0, 2)) if path_xy is None else np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    # 2 mm above the ground, so that the path is not hidden in the surface it lies on.
    path = np.round(np.c_[pxy, _ground_z(terrain, pxy, lo[2], hi[2]) + 2e-3], 4).tolist()
    return {
        "format": FORMAT, "title": title, "frames": len(idx), "legs": spec.n_legs,
        "length_unit": LENGTH_UNIT, "quat_scale": QUAT_SCALE, "time_unit": TIME_UNIT,
        "leg_directions": np.round(spec.leg_directions, 6).tolist(),
        "t": _b64(_fixed(time[idx] - time[0], TIME_UNIT, "time"), "<i4"), "t0": float(time[0]),
        "pos": _b64(_fixed(position[idx], LENGTH_UNIT, "position"), "<i4"),
        "quat": _b64(np.rint(q * QUAT_SCALE), "<i2"),
        "leg": _b64(_fixed(leg_lengths[idx], LENGTH_UNIT, "leg_lengths"), "<i4"),
        "path": path,
        "terrain": _terrain_payload(terrain, lo, hi),
        "range": {"x": [float(lo[0]), float(hi[0])], "y": [float(lo[1]), float(hi[1])],
                  "z": [float(lo[2]), float(hi[2])]},
        "aspect": {"x": 1.0, "y": 1.0, "z": max(0.15, float(span[2] / span[0]))},
    }


PAGE = """<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>{title}</title>
<style>body{{margin:0;font:14px sans-serif}}#echinus-bar{{display:flex;gap:8px;align-items:center;padding:4px 8px}}
#echinus-slider{{flex:1}}#echinus-replay{{width:100vw;height:calc(100vh - 40px)}}</style>
<script>{plotly}</script></head>
<body><div id="echinus-bar"><button id="echinus-play">play</button>
<select id="echinus-speed" title="playback speed"><option value="1">1x</option><option value="4" selected>4x</option>
<option value="16">16x</option><option value="64">64x</option></select>
<input id="echinus-slider" class="slider" type="range" min="0" max="0" value="0" step="1">
<span id="echinus-time">t = 0.00 s</span></div>
<div id="echinus-replay"></div><div id="echinus-status" data-drawn="0"></div>
<script type="application/json" id="echinus-data">{data}</script>
<script>{script}</script></body></html>
"""


def replay_html(
    spec: RobotSpec,
    time: NDArray[np.float64],
    position: NDArray[np.float64],
    orientation: NDArray[np.float64],
    leg_lengths: NDArray[np.float64],
    path_xy: NDArray[np.float64] | None = None,
    terrain: Terrain | None = None,
    title: str = "echinus replay",
) -> str:
    """The replay page as an HTML string (plotly.js embedded; no network needed)."""
    from plotly.offline import get_plotlyjs

    payload = replay_payload(spec, time, position, orientation, leg_lengths, path_xy, terrain, title)
    # "</" cannot end the JSON block early: JSON allows "<\\/" for "</".
    data = json.dumps(payload, separators=(",", ":")).replace("</", "<\\/")
    script = resources.files("echinus.eval").joinpath("replay.js").read_text(encoding="utf-8")
    return PAGE.format(title=html_lib.escape(title), plotly=get_plotlyjs(), data=data, script=script)


def write_replay(path: str | FsPath, *args: Any, **kw: Any) -> None:
    """Write ``replay_html(...)`` atomically to ``path``."""
    write_text(path, replay_html(*args, **kw))


__all__ = ["FORMAT", "decode", "frame_indices", "replay_html", "replay_payload", "write_replay"]
