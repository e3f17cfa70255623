"""The environments' ``rgb_array`` render: a small numpy rasteriser, no display, no matplotlib.

An orthographic camera follows the robot's centre from behind and to the right of the route (60 deg
from it, 30 deg down). Drawn back to front: the ground (a 0.1 m checkerboard mesh on the terrain's
surface, Lambert-shaded, so rolling shows against it), the route (blue, its end a green disk), then the
legs as lines from the centre to each foot sphere (red: touching the ground, orange: not), far ones
first, the hub between the far and the near half. Pure float64 numpy in a fixed order: the same state
gives the same image.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.terrain import Terrain
from echinus.util.quat import quat_to_matrix

HEIGHT, WIDTH = 240, 320  # [px]
VIEW_WIDTH = 1.2  # [m] of the scene across the image
GROUND_HALF = 0.8  # [m] the ground drawn around the robot
CELL = 0.1  # [m] checkerboard cell
AZIMUTH, ELEVATION = math.radians(60.0), math.radians(30.0)
SKY, GROUND = (np.array([0.80, 0.87, 0.95]), np.array([0.72, 0.66, 0.52]))
ROUTE, GOAL, LEG, HUB = (0.15, 0.35, 0.85), (0.1, 0.7, 0.2), (0.25, 0.25, 0.28), (0.1, 0.1, 0.12)
FOOT_CONTACT, FOOT_FREE = (0.85, 0.15, 0.1), (0.95, 0.6, 0.15)
LIGHT = np.array([0.3, -0.4, 0.87]) / np.linalg.norm([0.3, -0.4, 0.87])


def ground_heights(terrain: Terrain, xy: NDArray[np.float64], lo: float = -10.0, hi: float = 10.0) -> NDArray[
        np.float64]:
    """Heights [m] of the terrain's top surface at (M, 2) points: ``Terrain.ground_height``'s bisection,
    all points at once (40 halvings of 20 m: 2e-11 m)."""
    a, b = np.full(len(xy), lo), np.full(len(xy), hi)
    for _ in range(40):
        m = 0.5 * (a + b)
        above = terrain.signed_distance(np.column_stack([xy, m]))[0] > 0
        b, a = np.where(above, m, b), np.where(above, a, m)
    return 0.5 * (a + b)


class Canvas:
    """An (H, W, 3) float image in [0, 1] drawn on in order (painter's algorithm)."""

    def __init__(self, height: int, width: int) -> None:
        rows = np.linspace(0.0, 1.0, height)[:, None, None]
        self.img = np.broadcast_to(SKY * (1.0 - 0.15 * rows), (height, width, 3)).copy()
        self.h, self.w = height, width

    def triangle(self, p: NDArray[np.float64], color: NDArray[np.float64]) -> None:
        """Fill the triangle of (3, 2) pixel corners (x right, y down)."""
        x0, y0 = np.floor(p.min(axis=0)).astype(int)
        x1, y1 = np.ceil(p.max(axis=0)).astype(int)
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, self.w - 1), min(y1, self.h - 1)
        if x0 > x1 or y0 > y1:
            return
        ys, xs = np.mgrid[y0:y1 + 1, x0:x1 + 1] + 0.5
        e = [(p[(k + 1) % 3, 0] - p[k, 0]) * (ys - p[k, 1]) - (p[(k + 1) % 3, 1] - p[k, 1]) * (xs - p[k, 0])
             for k in range(3)]
        inside = ((e[0] >= 0) & (e[1] >= 0) & (e[2] >= 0)) | ((e[0] <= 0) & (e[1] <= 0) & (e[2] <= 0))
        self.img[y0:y1 + 1, x0:x1 + 1][inside] = color

    def disks(self, centres: NDArray[np.float64], radius: float, color: Any) -> None:
        """Fill disks of ``radius`` [px] at (K, 2) pixel centres."""
        r = int(math.ceil(radius))
        oy, ox = np.mgrid[-r:r + 1, -r:r + 1]
        keep = ox**2 + oy**2 <= radius**2 + 0.25
        ox, oy = ox[keep], oy[keep]
        c = np.round(np.asarray(centres, dtype=np.float64).reshape(-1, 2)).astype(int)
        xs, ys = (c[:, 0:1] + ox[None]).ravel(), (c[:, 1:2] + oy[None]).ravel()
        ok = (xs >= 0) & (xs < self.w) & (ys >= 0) & (ys < self.h)
        self.img[ys[ok], xs[ok]] = color

    def line(self, a: NDArray[np.float64], b: NDArray[np.float64], width: float, color: Any) -> None:
        n = int(np.ceil(2.0 * np.linalg.norm(b - a))) + 1  # a stamp every half pixel
        t = np.linspace(0.0, 1.0, n)[:, None]
        self.disks(a + t * (b - a), 0.5 * width, color)

    def image(self) -> NDArray[np.uint8]:
        return np.round(np.clip(self.img, 0.0, 1.0) * 255.0).astype(np.uint8)


class Camera:
    """Orthographic, looking at ``target`` [m]; ``heading`` [rad] is the route's."""

    def __init__(self, target: NDArray[np.float64], heading: float, height: int, width: int) -> None:
        phi = heading + AZIMUTH  # looking along phi from behind-right of the route
        self.fwd = np.array([math.cos(ELEVATION) * math.cos(phi), math.cos(ELEVATION) * math.sin(phi),
                             -math.sin(ELEVATION)])
        self.right = np.array([math.sin(phi), -math.cos(phi), 0.0])
        self.up = np.cross(self.right, self.fwd)
        self.target, self.scale, self.h, self.w = target, width / VIEW_WIDTH, height, width

    def project(self, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(..., 2) pixel coordinates and (...) depths (larger = farther) of (..., 3) world points."""
        q = np.asarray(p, dtype=np.float64) - self.target
        px = np.stack([0.5 * self.w + self.scale * (q @ self.right), 0.5 * self.h - self.scale * (q @ self.up)], -1)
        return px, q @ self.fwd


def render_robot(spec: Any, terrain: Terrain, state: Any, task: Any, height: int = HEIGHT,
                 width: int = WIDTH) -> NDArray[np.uint8]:
    """The (height, width, 3) uint8 image of a robot (``spec``: RobotSpec; ``state``: anything with
    position, orientation, leg_lengths and contact_forces, e.g. ``World.state``) on ``terrain`` with
    ``task``'s route (a RouteTask)."""
    pos = np.asarray(state.position, dtype=np.float64)
    cam = Camera(pos, float(task.heading), height, width)
    cv = Canvas(height, width)
    # Ground: a mesh of CELL squares on a grid fixed in the world, so it slides past as the robot rolls.
    i0, j0 = (np.floor((pos[:2] - GROUND_HALF) / CELL)).astype(int)
    n = int(round(2 * GROUND_HALF / CELL)) + 1
    gx, gy = np.meshgrid((i0 + np.arange(n + 1)) * CELL, (j0 + np.arange(n + 1)) * CELL, indexing="ij")
    gz = ground_heights(terrain, np.column_stack([gx.ravel(), gy.ravel()])).reshape(gx.shape)
    nodes = np.stack([gx, gy, gz], -1)
    a, b, c, d = nodes[:-1, :-1], nodes[1:, :-1], nodes[1:, 1:], nodes[:-1, 1:]  # (n, n, 3) cell corners
    tris = np.stack([np.stack([a, b, c], -2), np.stack([a, c, d], -2)], 2).reshape(-1, 3, 3)  # 2 per cell
    ii, jj = np.meshgrid(i0 + np.arange(n), j0 + np.arange(n), indexing="ij")
    check = np.repeat(np.where((ii + jj).ravel() % 2 == 0, 1.0, 0.85), 2)
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    lam = np.abs(nrm @ LIGHT) / np.maximum(np.linalg.norm(nrm, axis=1), 1e-12)
    shades = GROUND[None] * (check * (0.55 + 0.45 * lam))[:, None]
    px, depth = cam.project(tris)
    for k in np.argsort(-depth.mean(axis=1), kind="stable"):
        cv.triangle(px[k], shades[k])
    # The route on the ground, and its end.
    s = np.linspace(0.0, task.length, max(2, int(task.length / 0.02) + 1))
    xy = np.asarray(task.start) + s[:, None] * task.direction
    rp, _ = cam.project(np.column_stack([xy, ground_heights(terrain, xy) + 0.002]))
    for a2, b2 in zip(rp[:-1], rp[1:], strict=True):
        cv.line(a2, b2, 3.0, ROUTE)
    cv.disks(rp[-1:], 5.0, GOAL)
    # The legs, far ones first; the hub between the far and the near half.
    rot = quat_to_matrix(np.asarray(state.orientation, dtype=np.float64))
    dirs = np.asarray(spec.leg_directions) @ rot.T
    feet = pos + dirs * (np.asarray(state.leg_lengths) - spec.foot_radius)[:, None]
    touching = np.linalg.norm(np.asarray(state.contact_forces), axis=1) > 0.0
    fp, fd = cam.project(feet)
    cp, _ = cam.project(pos)
    foot_px = spec.foot_radius * cam.scale
    hub_drawn = False
    for k in np.argsort(-fd, kind="stable"):
        if not hub_drawn and fd[k] < 0.0:
            cv.disks(cp[None], 0.06 * cam.scale, HUB)
            hub_drawn = True
        cv.line(cp, fp[k], 3.0, LEG)
        cv.disks(fp[k][None], max(foot_px, 2.0), FOOT_CONTACT if touching[k] else FOOT_FREE)
    if not hub_drawn:
        cv.disks(cp[None], 0.06 * cam.scale, HUB)
    return cv.image()


def check_render_mode(render_mode: Any, modes: list[str]) -> str | None:
    """``render_mode`` as the constructor's argument: None or one of ``modes``, else a clear error."""
    from echinus.util import validation as v

    if render_mode is not None and render_mode not in modes:
        raise v.ConfigError(f"render_mode = {render_mode!r} is unknown; allowed: None, {', '.join(modes)}")
    return render_mode if render_mode is None else str(render_mode)


__all__ = ["Camera", "Canvas", "check_render_mode", "ground_heights", "render_robot"]
