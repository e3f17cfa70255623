"""Desired paths on the ground plane, arc-length parameterised (paper Sec. 4: line, S, O, L; Fig. 8-11).

Every path is stored as a polyline (analytic shapes are sampled finely: a circle of radius R with n
points has a length 2 pi R sin(pi/n)/(pi/n), 3e-6 short of 2 pi R for the default n = 720), so that all
queries are exact on the polyline: ``length`` [m], ``point_at(s)``, ``tangent_at(s)``,
``closest(p, s_min, s_max)`` and ``cross_track(points)``.

Presets (``Route.preset(name)``), sized for the prototype (0.41-0.81 m across, rolling 2-6 cm/s, so a
path takes 1-3 min), all starting at the origin heading +x:
  line    2 m straight along +x                                           length 2.000 m
  s       two opposite half circles of radius 0.8 m (an S, 3.2 m tall)    length 5.027 m
  o       a full circle of radius 0.8 m, counter-clockwise, centre (0, 0.8) length 5.027 m
  l       2 m along +x, then 2 m along +y (a right-angle turn)             length 4.000 m
  eight   a figure eight of two circles of radius 0.6 m touching at the origin, left loop
          counter-clockwise then right loop clockwise (self-crossing)     length 7.540 m

C++ twin: cpp/include/echinus/route.hpp (Polyline, the route as the tracker and scoring see it).
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import validation as v

PRESETS = ("line", "s", "o", "l", "eight")


ARC_POINTS = 720  # points per full circle when sampling arcs


def _arc(centre: tuple[float, float], radius: float, a0: float, a1: float, n_full: int) -> NDArray[np.float64]:
    n = max(2, int(math.ceil(abs(a1 - a0) / (2 * math.pi) * n_full)) + 1)
    a = np.linspace(a0, a1, n)
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)], axis=1)


MAX_LENGTH = 10_000.0  # [m] longest path: 10 km is 11 days at the robot's 1 cm/s


MAX_POINTS = 1_000_000  # vertices of a path


class Route:
    """A polyline path in the ground plane [m].

    Args:
        points: (M, 2) vertices, M >= 2; consecutive duplicates are removed.
        name: a label.
        closed: for a closed path the last point equals the first (added if missing).
    """

    def __init__(self, points: Any, name: str = "polyline", closed: bool = False) -> None:
        p = v.matrix(points, "path.points", 2)
        if p.shape[0] < 2:
            raise v.ConfigError(f"path.points has {p.shape[0]} point(s); at least 2 distinct points are needed")
        if closed and np.linalg.norm(p[-1] - p[0]) > 1e-12:
            p = np.vstack([p, p[:1]])
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-12])
        p = p[keep]
        if p.shape[0] < 2:
            raise v.ConfigError("path.points needs at least 2 distinct points")
        seg = np.diff(p, axis=0)
        total = float(np.sum(np.linalg.norm(seg, axis=1)))
        if not total <= MAX_LENGTH:  # scoring samples the path every cm: refused before that allocation
            raise v.ConfigError(f"path.points: the path is {total:.4g} m long; the limit is {MAX_LENGTH:g} m")
        if p.shape[0] > MAX_POINTS:
            raise v.ConfigError(f"path.points has {p.shape[0]} points; the limit is {MAX_POINTS}")
        self.points = np.ascontiguousarray(p)
        self.points.setflags(write=False)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._dir = seg / self._seg_len[:, None]
        self._s = np.concatenate([[0.0], np.cumsum(self._seg_len)])
        self.name = name
        self.closed = bool(closed)

    # ----------------------------------------------------------------- queries
    @property
    def length(self) -> float:
        """Arc length [m]."""
        return float(self._s[-1])

    @property
    def start(self) -> NDArray[np.float64]:
        return self.points[0].copy()

    @property
    def end(self) -> NDArray[np.float64]:
        return self.points[-1].copy()

    @property
    def arc_lengths(self) -> NDArray[np.float64]:
        """Arc length [m] at each vertex."""
        return self._s.copy()

    def _segment(self, s: Any) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        # np.minimum/np.maximum, not np.clip: the same values, without np.clip's Python-level overhead
        # (scoring calls this hundreds of thousands of times per reproduce)
        s = np.minimum(np.maximum(np.asarray(s, dtype=np.float64), 0.0), self.length)
        k = np.minimum(np.maximum(np.searchsorted(self._s, s, side="right") - 1, 0), len(self._seg_len) - 1)
        return k, s - self._s[k]

    def point_at(self, s: Any) -> NDArray[np.float64]:
        """Point(s) at arc length s [m] (clamped to [0, length]); shape (2,) or (..., 2)."""
        k, u = self._segment(s)
        return self.points[k] + self._dir[k] * np.asarray(u)[..., None]

    def tangent_at(self, s: Any) -> NDArray[np.float64]:
        """Unit tangent(s) at arc length s (of the segment containing s)."""
        k, _ = self._segment(s)
        return self._dir[k].copy()

    def closest(
        self, p: Any, s_min: float = 0.0, s_max: float | None = None
    ) -> tuple[float, NDArray[np.float64], float]:
        """The point of the path nearest to p within arc lengths [s_min, s_max].

        Returns (s, point, distance) [m]; ties go to the smallest s (so a closed path's start wins
        over its end, and a search window ahead of the progress picks the first pass)."""
        q = v.vector(p, "p", 2)
        lo = max(0.0, float(s_min))
        hi = self.length if s_max is None else min(self.length, float(s_max))
        if hi < lo:
            hi = lo
        last = len(self._seg_len) - 1
        k0 = min(max(int(np.searchsorted(self._s, lo, side="right")) - 1, 0), last)
        k1 = min(max(int(np.searchsorted(self._s, hi, side="left")) - 1, 0), last)
        k1 = max(k0, k1)
        a = self.points[k0 : k1 + 1]
        t = np.sum((q - a) * self._dir[k0 : k1 + 1], axis=1)
        s_seg = self._s[k0 : k1 + 1] + np.minimum(np.maximum(t, 0.0), self._seg_len[k0 : k1 + 1])
        s_seg = np.minimum(np.maximum(s_seg, lo), hi)
        pts = self.point_at(s_seg)
        d = np.linalg.norm(pts - q, axis=1)
        m = int(np.argmin(d))  # first minimum = smallest s
        return float(s_seg[m]), pts[m], float(d[m])

    def cross_track(self, points: Any) -> NDArray[np.float64]:
        """Unsigned distance [m] of each of the (K, 2) points to the whole path: exact, the minimum over
        every segment of the distance to it (compiled, cpp/include/echinus/route.hpp; tests compare it
        with the same formula over all segments in NumPy)."""
        from echinus import _core

        q = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        return np.asarray(_core.route_cross_track(*self.arrays(), q))

    def progress(self, points: Any, window: float) -> NDArray[np.float64]:
        """Forward-only progress [m] along the path of the (K, 2) points, as the tracker measures it:
        each point's nearest arc length within [s, s + window] of the progress s so far (compiled;
        ``echinus.eval.scoring.path_progress`` is the Python reference it equals bit for bit)."""
        from echinus import _core

        q = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        return np.asarray(_core.route_progress(*self.arrays(), q, float(window)))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(points, unit directions, vertex arc lengths, segment lengths), C-contiguous: the compiled
        Polyline's input (the tracker's route and the scoring)."""
        return self.points, self._dir, self._s, self._seg_len

    def __repr__(self) -> str:
        return f"Route({self.name!r}, {len(self.points)} points, length={self.length:.3f} m, closed={self.closed})"

    # ----------------------------------------------------------------- shapes
    @classmethod
    def line(cls, length: float = 2.0, heading: float = 0.0) -> Route:
        """A straight line of ``length`` [m] from the origin along ``heading`` [rad]."""
        L = v.positive(length, "length", unit="m")
        return cls([[0.0, 0.0], [L * math.cos(heading), L * math.sin(heading)]], name="line")

    @classmethod
    def circle(cls, radius: float = 0.8, n: int = ARC_POINTS) -> Route:
        """The paper's O: a counter-clockwise circle through the origin, centre (0, radius)."""
        r = v.positive(radius, "radius", unit="m")
        pts = _arc((0.0, r), r, -math.pi / 2, 1.5 * math.pi, n)
        return cls(pts, name="o", closed=True)

    @classmethod
    def s_curve(cls, radius: float = 0.8, n: int = ARC_POINTS) -> Route:
        """An S: a counter-clockwise half circle (centre (0, r)), then a clockwise one (centre (0, 3r))."""
        r = v.positive(radius, "radius", unit="m")
        a = _arc((0.0, r), r, -math.pi / 2, math.pi / 2, n)
        b = _arc((0.0, 3 * r), r, -math.pi / 2, -1.5 * math.pi, n)
        return cls(np.vstack([a, b[1:]]), name="s")

    @classmethod
    def l_shape(cls, first: float = 2.0, second: float = 2.0) -> Route:
        """An L: ``first`` [m] along +x, then ``second`` [m] along +y."""
        a = v.positive(first, "first", unit="m")
        b = v.positive(second, "second", unit="m")
        return cls([[0.0, 0.0], [a, 0.0], [a, b]], name="l")

    @classmethod
    def figure_eight(cls, radius: float = 0.6, n: int = ARC_POINTS) -> Route:
        """Two circles of ``radius`` [m] touching at the origin: the left one counter-clockwise, then
        the right one clockwise; the path passes the origin three times (start, middle, end)."""
        r = v.positive(radius, "radius", unit="m")
        a = _arc((0.0, r), r, -math.pi / 2, 1.5 * math.pi, n)
        b = _arc((0.0, -r), r, math.pi / 2, -1.5 * math.pi, n)
        return cls(np.vstack([a, b[1:]]), name="eight")

    @classmethod
    def polyline(cls, points: Any, closed: bool = False, name: str = "polyline") -> Route:
        return cls(points, name=name, closed=closed)

    @classmethod
    def preset(cls, name: str) -> Route:
        """A preset path by name: line, s, o, l, eight (see the module docstring)."""
        makers = {"line": cls.line, "s": cls.s_curve, "o": cls.circle, "l": cls.l_shape, "eight": cls.figure_eight}
        key = str(name).lower()
        if key not in makers:
            raise v.ConfigError(f"path = {name!r} is unknown; allowed: {', '.join(PRESETS)}")
        return makers[key]()

    # ----------------------------------------------------------------- files
    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> Route:
        """``{preset = "s"}`` or ``{points = [[x, y], ...], closed = false, name = "..."}``."""
        v.known_keys(table, {"preset", "points", "waypoints", "closed", "name"}, "path", source)
        if "preset" in table:
            return cls.preset(table["preset"])
        pts = table.get("points", table.get("waypoints"))
        if pts is None:
            raise v.ConfigError(f"{v.where(source, 'path')}: needs 'preset' or 'points'")
        try:
            closed = v.boolean(table.get("closed", False), "path.closed")
            return cls(pts, name=str(table.get("name", "polyline")), closed=closed)
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Route:
        """Load ``[path]`` (or the top-level table) from a TOML file."""
        data = v.load_toml(path, "path file")
        return cls.from_dict(data.get("path", data), source=str(path))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], closed: bool = False) -> Route:
        """Waypoints from a CSV with columns x, y [m] (a header row ``x,y`` or ``x [m],y [m]`` is optional)."""
        p = FsPath(path)
        rows: list[list[float]] = []
        text = v.read_text(p, "waypoint file", "CSV")
        for n, line in enumerate(text.splitlines(), start=1):
            try:
                row = next(csv.reader([line]), [])
            except csv.Error as e:
                raise v.ConfigError(f"{p}: line {n} is not CSV: {e}") from None
            if not row or row[0].lstrip().startswith("#"):
                continue
            try:
                rows.append([float(row[0]), float(row[1])])
            except (ValueError, IndexError):
                if n == 1 and not rows:
                    continue  # header
                raise v.ConfigError(f"{p}: line {n} = {row[:3]!r} is not 'x, y' numbers") from None
        try:
            return cls(rows if rows else np.zeros((0, 2)), name=p.stem, closed=closed)
        except v.ConfigError as e:
            raise v.ConfigError(f"{p}: {e}") from None
