"""The circle-drawing tracker of the paper's Fig. 6 (Sec. 3.3), with forward-only progress and obstacles.

Each update takes the robot centre p (x, y) [m] and returns the heading [rad] for the gait law:
  1. progress: the closest path point is searched only in [s, s + window] ahead of the progress s,
     and s never decreases; closed (O) and self-crossing (figure eight) paths are followed in order.
  2. far rule: if the distance d from p to that closest point exceeds the lookahead radius L
     (default: the robot radius, RobotSpec.radius), head straight to the closest point, i.e.
     perpendicular to the path.
  3. circle rule: otherwise draw the circle of radius L about p and head to its first intersection
     with the path ahead of the closest point (closed form, as Nav2 Regulated Pure Pursuit's
     ``circleSegmentIntersection``); near the end, head to the end point.
  4. obstacles (circles and boxes, inflated by ``clearance``, default 1.5 lookaheads): the path is
     replanned around each (inflated, bounding) circle it enters: the part inside is replaced by the
     shorter arc of that circle (``detour``), and rules 1-3 track the replanned path. A robot that
     still ends up inside an obstacle's bare radius + half the clearance heads straight out.
  5. done: within ``goal_tolerance`` of the end with the progress within L of the path's end.

C++ twin: cpp/include/echinus/tracker.hpp (the compiled Tracker, operation for operation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.routes import Route
from echinus.util import validation as v


def circle_segment_intersection(p1: Any, p2: Any, r: float) -> NDArray[np.float64]:
    """Intersection of the circle of radius r about the origin with the segment p1 -> p2, for p1 inside
    (|p1| <= r) and p2 outside (|p2| >= r): the point p1 + t (p2 - p1), t in [0, 1], with |.| = r.

    Closed form (Nav2 RPP): t = (-b + sqrt(b^2 - a c)) / a with a = |d|^2, b = p1.d, c = |p1|^2 - r^2."""
    # Scalar sums, in the order of tracker.hpp (bit-equal to the compiled tracker).
    a1 = np.asarray(p1, dtype=np.float64)
    d = np.asarray(p2, dtype=np.float64) - a1
    a = float(d[0] * d[0] + d[1] * d[1])
    if a == 0.0:
        return a1.copy()
    b = float(a1[0] * d[0] + a1[1] * d[1])
    c = float(a1[0] * a1[0] + a1[1] * a1[1]) - r * r
    t = (-b + math.sqrt(max(b * b - a * c, 0.0))) / a
    return a1 + min(max(t, 0.0), 1.0) * d


@dataclass(frozen=True)
class CircleObstacle:
    """A round obstacle: centre (x, y) [m], radius [m]."""

    centre: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", tuple(v.vector(self.centre, "obstacle.centre", 2)))
        v.positive(self.radius, "obstacle.radius", unit="m")

    def bounding(self) -> tuple[NDArray[np.float64], float]:
        return np.asarray(self.centre), float(self.radius)


@dataclass(frozen=True)
class BoxObstacle:
    """An axis-aligned box: centre (x, y) [m], half sizes (hx, hy) [m]; avoided by its bounding circle."""

    centre: tuple[float, float]
    half_size: tuple[float, float]

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", tuple(v.vector(self.centre, "obstacle.centre", 2)))
        hs = v.vector(self.half_size, "obstacle.half_size", 2)
        for n, x in zip("xy", hs, strict=False):
            v.positive(x, f"obstacle.half_size.{n}", unit="m")
        object.__setattr__(self, "half_size", tuple(hs))

    def bounding(self) -> tuple[NDArray[np.float64], float]:
        return np.asarray(self.centre), float(math.hypot(*self.half_size))


Obstacle = CircleObstacle | BoxObstacle


def segment_hits_circle(a: Any, b: Any, c: Any, r: float) -> bool:
    """Whether the segment a -> b passes within distance r of point c."""
    a = np.asarray(a, dtype=np.float64)
    d = np.asarray(b, dtype=np.float64) - a
    w = np.asarray(c, dtype=np.float64) - a
    L2 = float(d @ d)
    t = 0.0 if L2 == 0.0 else min(max(float(w @ d) / L2, 0.0), 1.0)
    return float(np.linalg.norm(a + t * d - c)) < r


@dataclass
class Command:
    """One tracker output: heading [rad], target point [m], progress s [m], distance to the path [m],
    mode ('approach' = far rule, 'follow' = circle rule, 'avoid', 'done') and done."""

    heading: float
    target: NDArray[np.float64]
    progress: float
    cross_track: float
    mode: str
    done: bool


@dataclass
class Tracker:
    """Circle-drawing tracker (Fig. 6).

    Args:
        path: the desired path.
        lookahead: lookahead radius L [m] (use ``RobotSpec.radius``; 0.20592 m for paper12).
        window: how far ahead of the progress the closest point is searched [m] (default max(4 L, 0.5)).
        goal_tolerance: distance to the end that counts as reached [m].
        obstacles: circles and boxes to avoid.
        clearance: inflation of every obstacle [m] (default: 1.5 lookaheads: the robot's radius plus the
            half lookahead by which the circle rule cuts inside a curve).
    """

    path: Route
    lookahead: float = 0.20592
    window: float | None = None
    goal_tolerance: float = 0.05
    obstacles: list[Any] = field(default_factory=list)
    clearance: float | None = None
    progress: float = field(default=0.0, init=False)

    def __post_init__(self) -> None:
        self.base_path = self.path
        self._initial_obstacles = list(self.obstacles)
        self.lookahead = v.positive(self.lookahead, "lookahead", unit="m")
        if self.window is None:
            self.window = max(4 * self.lookahead, 0.5)
        else:
            self.window = v.positive(self.window, "window", unit="m")
        self.goal_tolerance = v.positive(self.goal_tolerance, "goal_tolerance", unit="m")
        self.clearance = (1.5 * self.lookahead if self.clearance is None
                          else v.nonneg(self.clearance, "clearance", unit="m"))
        for n, o in enumerate(self.obstacles):
            if not isinstance(o, (CircleObstacle, BoxObstacle)):
                raise v.ConfigError(f"obstacles[{n}] = {o!r} is not a CircleObstacle or BoxObstacle")
        if self.obstacles:
            self._replan()

    def add_obstacle(self, obstacle: Any) -> None:
        """An obstacle that appears while tracking: replan the path around it from here on."""
        if not isinstance(obstacle, (CircleObstacle, BoxObstacle)):
            raise v.ConfigError(f"obstacle = {obstacle!r} is not a CircleObstacle or BoxObstacle")
        self.obstacles.append(obstacle)
        self._replan()

    def _replan(self) -> None:
        here = self.path.point_at(self.progress)
        path = self.base_path
        for o in self.obstacles:
            c, r = o.bounding()
            path = detour(path, c, r + float(self.clearance or 0.0))
        self.path = path
        # Progress continues from the same place on the replanned path.
        s0 = max(0.0, self.progress - float(self.window or 0.0))
        self.progress = path.closest(here, s0, self.progress + 2 * float(self.window or 0.0))[0]

    def reset(self) -> None:
        """Back to the start: progress 0, the constructor's obstacles only (obstacles that appeared
        during a run are forgotten) and the path replanned around them."""
        self.progress = 0.0
        self.obstacles = list(self._initial_obstacles)
        self.path = self.base_path
        if self.obstacles:
            self._replan()

    # ------------------------------------------------------------------ geometry
    def lookahead_point(self, p: NDArray[np.float64], s0: float) -> NDArray[np.float64]:
        """First intersection of the circle (p, L) with the path after arc length s0; the end point if
        the rest of the path lies inside the circle."""
        path, L = self.path, self.lookahead
        s_v = path.arc_lengths
        k0 = int(np.searchsorted(s_v, s0, side="right"))  # first vertex strictly after s0
        prev = path.point_at(s0) - p
        # The first vertex at or beyond the circle, searched in growing blocks (vectorised: paths
        # sampled finely have many vertices inside one lookahead).
        k = k0
        block = 32
        while k < len(s_v):
            rel = path.points[k : k + block] - p
            out = np.flatnonzero(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1] >= L * L)
            if out.size:
                j = k + int(out[0])
                before = prev if j == k0 else path.points[j - 1] - p
                return p + circle_segment_intersection(before, path.points[j] - p, L)
            k += block
            block *= 2
        return path.end

    def update(self, position: Any) -> Command:
        """A heading for the robot centre at ``position`` (x, y[, z]) [m]."""
        p = np.asarray(position, dtype=np.float64)[:2]
        path, L = self.path, self.lookahead
        s_c, foot, d = path.closest(p, self.progress, self.progress + float(self.window or 0.0))
        self.progress = max(self.progress, s_c)
        e = path.end - p
        end_dist = math.sqrt(e[0] * e[0] + e[1] * e[1])
        if self.progress >= path.length - L and end_dist <= self.goal_tolerance:
            return Command(self._heading_to(path.end - p, path.tangent_at(path.length)), path.end, self.progress, d,
                           "done", True)
        if d > L:
            target, mode = foot, "approach"
        else:
            target, mode = self.lookahead_point(p, s_c), "follow"
            if self.progress >= path.length - L:
                target = path.end
        heading = self._heading_to(target - p, path.tangent_at(self.progress))
        avoid = self._avoid(p, target, heading)
        if avoid is not None:
            heading, mode = avoid, "avoid"
        return Command(heading, target, self.progress, d, mode, False)

    @staticmethod
    def _heading_to(delta: NDArray[np.float64], fallback: NDArray[np.float64]) -> float:
        if math.sqrt(delta[0] * delta[0] + delta[1] * delta[1]) < 1e-12:
            delta = fallback
        return float(math.atan2(delta[1], delta[0]))

    def _avoid(self, p: NDArray[np.float64], target: NDArray[np.float64], heading: float) -> float | None:
        """Inside an obstacle's bare radius + half the clearance (the detour is R + clearance): head
        straight out; otherwise None (the replanned path already goes around)."""
        for o in self.obstacles:
            c, r = o.bounding()
            w = c - p
            dist = math.sqrt(w[0] * w[0] + w[1] * w[1])
            if dist <= r + 0.5 * float(self.clearance or 0.0):
                return math.atan2(-w[1], -w[0]) if dist > 1e-12 else heading
        return None


def detour(path: Route, centre: Any, radius: float, spacing: float = 0.01) -> Route:
    """``path`` with every stretch inside the circle (centre, radius) replaced by the shorter arc of
    that circle between where the path enters and leaves it (the path is resampled at ``spacing``)."""
    c = np.asarray(centre, dtype=np.float64)
    n = max(2, int(math.ceil(path.length / spacing)) + 1)
    pts = path.point_at(np.linspace(0.0, path.length, n))
    inside = np.linalg.norm(pts - c, axis=1) < radius
    if not np.any(inside):
        return path
    out: list[NDArray[np.float64]] = []
    k = 0
    while k < n:
        if not inside[k]:
            out.append(pts[k])
            k += 1
            continue
        j = k
        while j < n and inside[j]:
            j += 1
        a = pts[k - 1] if k > 0 else pts[k]
        b = pts[j] if j < n else pts[j - 1]
        ta, tb = math.atan2(*(a - c)[::-1]), math.atan2(*(b - c)[::-1])
        sweep = _wrap(tb - ta)  # the shorter way round
        m = max(2, int(math.ceil(abs(sweep) * radius / spacing)) + 1)
        ang = ta + np.linspace(0.0, sweep, m)
        out.extend(c + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1))
        k = j
    return Route(np.asarray(out), name=f"{path.name}+detour", closed=path.closed)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
