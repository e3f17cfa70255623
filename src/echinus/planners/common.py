"""Geometry the two baseline planners share: support faces, rolling about an edge, rate-limited leg
commands, signed offsets from a path.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.routes import Route
from echinus.model.robot import RobotSpec

METHODS = ("discrete", "ik")


# ----------------------------------------------------------------------------- rotation helpers
def _axis_angle(axis: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _min_rotation(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The smallest rotation taking unit vector a to unit vector b."""
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    if s < 1e-15:
        return np.eye(3)
    return _axis_angle(axis / s, math.atan2(s, c))


def _path_meta(path: Route) -> dict[str, Any]:
    return {"name": path.name, "points": path.points.tolist(), "closed": path.closed}


def _unit2(x: NDArray[np.float64]) -> NDArray[np.float64]:
    n = float(np.linalg.norm(x))
    return x / n if n > 1e-12 else np.array([1.0, 0.0])


def _rate_limited_commands(
    spec: RobotSpec, lengths: NDArray[np.float64], tick: float, l0: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """Commands = finite differences of the planned lengths, clipped to +-leg_speed; returns the
    commands, the leg lengths they actually produce (integrated, within the stroke) and the number of
    (tick, leg) entries that were clipped. Compiled (actuator.hpp rate_limit; ``rate_limited_reference``
    is the readable form it equals bit for bit)."""
    from echinus import _core

    lo, hi = spec.leg_length_min, spec.leg_length_max
    want = np.ascontiguousarray(np.minimum(np.maximum(lengths, lo), hi), dtype=np.float64)
    cmds, out, clipped = _core.rate_limit(want, np.ascontiguousarray(l0, dtype=np.float64), float(tick),
                                          float(spec.leg_speed), float(lo), float(hi))
    return np.asarray(cmds), np.asarray(out), int(clipped)


def rate_limited_reference(
    spec: RobotSpec, lengths: NDArray[np.float64], tick: float, l0: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    """``_rate_limited_commands`` in plain Python floats (the tests' reference)."""
    vmax = spec.leg_speed
    lo, hi = spec.leg_length_min, spec.leg_length_max
    cmds = np.empty_like(lengths)
    out = np.empty_like(lengths)
    want = np.minimum(np.maximum(lengths, lo), hi)
    limit = vmax * (1 + 1e-12)
    clipped = 0
    for i in range(lengths.shape[1]):
        prev = float(l0[i])
        us, ls = [], []
        for w in want[:, i].tolist():
            u = (w - prev) / tick
            if abs(u) > limit:
                clipped += 1
            u = min(max(u, -vmax), vmax)
            prev = min(max(prev + u * tick, lo), hi)
            us.append(u)
            ls.append(prev)
        cmds[:, i], out[:, i] = us, ls
    return cmds, out, clipped


def _feet(spec: RobotSpec, c: NDArray[np.float64], r: NDArray[np.float64], lengths: NDArray[np.float64]) -> Any:
    """Foot sphere centres in the world."""
    return c[None, :] + (spec.leg_directions @ r.T) * (lengths - spec.foot_radius)[:, None]


def _stance_face(spec: RobotSpec, c: NDArray[np.float64], r: NDArray[np.float64],
                 lengths: NDArray[np.float64]) -> tuple[int, int, int]:
    z = _feet(spec, c, r, lengths)[:, 2]
    idx = np.argsort(z, kind="stable")[:3]
    return tuple(int(i) for i in sorted(idx))  # type: ignore[return-value]


def _roll_about(c: NDArray[np.float64], r: NDArray[np.float64], p: NDArray[np.float64], axis: NDArray[np.float64],
                normal: NDArray[np.float64], phi: float, foot_radius: float) -> Any:
    """Rigid rolling about the horizontal line through foot centres (point p, direction axis) by phi,
    the two pivot foot spheres rolling without slip (their centres move foot_radius * phi along
    ``normal``). Returns the new centre and rotation."""
    rot = _axis_angle(axis, phi)
    shift = foot_radius * phi * np.array([normal[0], normal[1], 0.0])
    return p + rot @ (c - p) + shift, rot @ r


def signed_offsets(path: Route, xy: Any) -> NDArray[np.float64]:
    """Signed cross-track offset [m] of (K, 2) points: positive to the left of the path's direction
    at the nearest point (for a straight line, the lateral coordinate)."""
    q = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    out = np.empty(len(q))
    for k, p in enumerate(q):
        s, foot, dist = path.closest(p)
        t = path.tangent_at(s)
        side = t[0] * (p[1] - foot[1]) - t[1] * (p[0] - foot[0])
        out[k] = math.copysign(dist, side) if dist > 0 else 0.0
    return out


# ----------------------------------------------------------------------------- statics
def _hull(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull of 2-D points, counter-clockwise, collinear points dropped (monotone chain; plain
    floats: the planners call this every tick for two to five feet)."""
    p = sorted(set(pts))
    if len(p) <= 2:
        return p

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 1e-15:
                out.pop()
            out.append(q)
        return out

    return half(p)[:-1] + half(p[::-1])[:-1]


def _segment_distance(q: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    tx, ty = b[0] - a[0], b[1] - a[1]
    u = min(1.0, max(0.0, ((q[0] - a[0]) * tx + (q[1] - a[1]) * ty) / max(tx * tx + ty * ty, 1e-30)))
    return math.hypot(q[0] - a[0] - u * tx, q[1] - a[1] - u * ty)


def support_margin(feet_xy: Any, point: Any) -> float:
    """Static margin [m] of ``point`` (the centre of mass, projected) in the support polygon of the
    feet (M, 2): its distance to the polygon's nearest edge, positive inside, negative outside. With two
    feet (a line) or one it is minus the distance to that support (never positive); -inf with none."""
    f = [(float(x), float(y)) for x, y in np.asarray(feet_xy, dtype=np.float64).reshape(-1, 2)]
    q = (float(point[0]), float(point[1]))
    if not f:
        return -math.inf
    h = _hull(f)
    if len(h) == 1:
        return -math.hypot(q[0] - h[0][0], q[1] - h[0][1])
    if len(h) == 2:
        return -_segment_distance(q, h[0], h[1])
    edges = list(zip(h, h[1:] + h[:1], strict=True))
    inside = [((b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])) / math.hypot(b[0] - a[0], b[1] - a[1])
              for a, b in edges]
    if min(inside) >= 0:
        return min(inside)
    return -min(_segment_distance(q, a, b) for a, b in edges)
