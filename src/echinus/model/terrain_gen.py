"""Seeded terrain generators of the terrain benchmark (docs/experiments.md, "Terrain benchmark").

Each family turns one integer seed into a terrain for a straight route along +x from the origin
(the start is kept clear: the robot never starts inside a solid). Every draw comes from
``numpy.random.default_rng([family tag, seed])``, so one seed gives the same terrain in every
process and the families' streams are independent.

| family | what one seed draws |
|---|---|
| ``boards`` | the paper's rough terrain: ``Terrain.boards`` piles up to 0.2 m (50 % of the robot) |
| ``slope`` | U(5, 25) deg, uphill U(0, 360) deg from the route, from a level landing at the start |
| ``heightfield`` | smoothed Gaussian noise: RMS height U(1, 4) cm, correlation length U(0.2, 0.6) m |
| ``steps`` | 1-3 straight steps of U(2, 8) cm across the route, yawed U(-30, 30) deg, all up or all down |
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from echinus.model.terrain import Terrain
from echinus.util import validation as v

FAMILIES = ("boards", "slope", "heightfield", "steps")


_TAGS = {name: 0x7465_7272 + i for i, name in enumerate(FAMILIES)}  # one random stream per family


SLOPE_CLEAR = 0.25  # [m] > the resting feet's distance from the centre (0.13 m for paper12)


_UP_TAG = 0x7570_6869  # the straight-uphill draw's random stream (training's "uphill", experiment 10)


def sunk_plane(angle_deg: float, uphill_deg: float | None = None) -> Terrain:
    """A plane rising by ``angle_deg`` towards ``uphill_deg`` (from +x towards +y; None: straight along
    +x), sunk SLOPE_CLEAR x tan(angle) below the start, so the robot's level resting pose (which
    make_plant and the loop start from) has every foot above it and settles onto the slope. The one
    construction of tune's, training's and experiment 10's slopes."""
    ra = math.radians(angle_deg)
    if uphill_deg is None:
        n = (-math.sin(ra), 0.0, math.cos(ra))
    else:
        ru = math.radians(uphill_deg)
        n = (-math.sin(ra) * math.cos(ru), -math.sin(ra) * math.sin(ru), math.cos(ra))  # falls away from uphill
    return Terrain.plane(n, -SLOPE_CLEAR * math.tan(ra) * math.cos(ra))


def uphill(seed: int, angle_deg: tuple[float, float]) -> tuple[Terrain, float]:
    """The plane rising straight along the route (+x) by U(angle_deg) deg drawn from ``seed``, and the
    angle [deg]."""
    a = float(np.random.default_rng([_UP_TAG, int(seed)]).uniform(*angle_deg))
    return sunk_plane(a), a


def within_healthy_time(hurt: dict[str, Any], healthy: dict[str, Any], factor: float = 3.0) -> bool:
    """The dead-leg rule (issue 23, experiment 10): the hurt run reached the end within ``factor`` x the
    same seed's healthy time (and the healthy run reached it)."""
    return (hurt.get("outcome") == "reached" and healthy.get("outcome") == "reached"
            and float(hurt["duration_s"]) <= factor * float(healthy["duration_s"]))


@dataclass(frozen=True)
class TerrainDraw:
    """A generated terrain and the parameters its seed drew (SI units; angles in degrees)."""

    family: str
    seed: int
    terrain: Terrain
    params: dict[str, float]


def _rng(family: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([_TAGS[family], int(seed)])


def boards(seed: int, length: float = 3.0, max_height: float = 0.2) -> TerrainDraw:
    """Experiment 5's boards (eval/experiments/rough.py): 3.75 piles per m^2 in (0.3, length) x
    (-0.6, 0.6) m, piled up to ``max_height`` [m]. Uses ``Terrain.boards``'s own seeding, so seed i
    is experiment 5's trial i."""
    area = (0.3, length, -0.6, 0.6)
    count = max(1, round(3.75 * (area[1] - area[0]) * (area[3] - area[2])))
    t = Terrain.boards(seed=int(seed), max_height=max_height, count=count, area=area)
    return TerrainDraw("boards", int(seed), t, {"max_height_m": max_height, "piles": float(count)})


def slope(seed: int, angle_deg: tuple[float, float] = (5.0, 25.0), landing: float = 0.35) -> TerrainDraw:
    """A slope of U(angle_deg) [deg] whose uphill direction is ``uphill_deg`` from the route (+x):
    0 = climbing, 180 = descending, 90 = across. The start is a level landing at z = 0 reaching
    ``landing`` [m] up and down the slope (a robot resting on a steep slope presses its feet into
    it); beyond it the ground rises (plane) and falls (a tilted slab 8 m long) at the same angle."""
    rng = _rng("slope", seed)
    a = float(rng.uniform(*angle_deg))
    up = float(rng.uniform(0.0, 360.0))
    phi, ta, d = math.radians(up), math.radians(a), float(landing)
    u = np.array([math.cos(phi), math.sin(phi)])
    rise = Terrain.plane((-math.sin(ta) * u[0], -math.sin(ta) * u[1], math.cos(ta)), -math.sin(ta) * d)
    t = rise.with_box((0.0, 0.0, -0.5), (d, 4.0, 0.5), phi)  # the landing, top at z = 0
    # The falling side: a slab whose top face is the plane through (-d u, 0) tilted by a (local x uphill).
    q = np.array([math.cos(phi / 2), 0.0, 0.0, math.sin(phi / 2)])
    qy = np.array([math.cos(-ta / 2), 0.0, math.sin(-ta / 2), 0.0])
    qq = np.array([q[0] * qy[0] - q[3] * qy[3], q[0] * qy[1] - q[3] * qy[2], q[0] * qy[2] + q[3] * qy[1],
                   q[3] * qy[0] + q[0] * qy[3]])  # q * qy (qy has only y, q only z)
    xl = np.array([math.cos(ta) * u[0], math.cos(ta) * u[1], math.sin(ta)])
    zl = np.array([-math.sin(ta) * u[0], -math.sin(ta) * u[1], math.cos(ta)])
    c = np.array([-d * u[0], -d * u[1], 0.0]) - 4.0 * xl - 0.5 * zl
    t = t.with_box(c, (4.0, 4.0, 0.5), 0.0, qq)
    return TerrainDraw("slope", int(seed), t, {"angle_deg": a, "uphill_deg": up, "landing_m": d})


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: float, rms: float,
                 corr_length: float) -> np.ndarray:
    """Gaussian noise smoothed by a Gaussian kernel of standard deviation ``corr_length`` [m], then
    shifted to zero mean and scaled to exactly ``rms`` [m] RMS height."""
    from scipy.ndimage import gaussian_filter

    z = gaussian_filter(rng.standard_normal(shape), sigma=corr_length / cell, mode="reflect")
    z = z - z.mean()
    return np.asarray(z * (rms / max(float(np.sqrt(np.mean(z * z))), 1e-300)))


def heightfield(seed: int, length: float = 3.0, rms: tuple[float, float] = (0.01, 0.04),
                corr_length: tuple[float, float] = (0.2, 0.6), cell: float = 0.05,
                margin: float = 1.5) -> TerrainDraw:
    """Rolling ground: smoothed noise of RMS height U(rms) [m] and correlation length
    U(corr_length) [m] on a ``cell`` [m] grid covering the route plus ``margin`` [m] on every side.
    The ground is levelled to 0 within 0.4 m of the start (blended over 0.3 m), and a plane 0.5 m
    below the lowest sample catches a robot that leaves the grid (it then counts as fallen)."""
    rng = _rng("heightfield", seed)
    h_rms, ell = float(rng.uniform(*rms)), float(rng.uniform(*corr_length))
    nx = int(math.ceil((length + 2 * margin) / cell)) + 1
    ny = int(math.ceil(2 * margin / cell)) + 1
    z = smooth_noise(rng, (nx, ny), cell, h_rms, ell)
    origin = np.array([-margin, -margin])
    gx = origin[0] + cell * np.arange(nx)
    gy = origin[1] + cell * np.arange(ny)
    r = np.hypot(gx[:, None], gy[None, :])
    z = z * np.clip((r - 0.4) / 0.3, 0.0, 1.0)  # a level start, blended into the noise
    t = Terrain.flat(float(z.min()) - 0.5).with_heightfield(z, cell, origin)
    return TerrainDraw("heightfield", int(seed), t, {"rms_m": h_rms, "corr_length_m": ell,
                                                     "max_m": float(z.max()), "min_m": float(z.min())})


def steps(seed: int, length: float = 3.0, rise: tuple[float, float] = (0.02, 0.08),
          max_yaw_deg: float = 30.0) -> TerrainDraw:
    """1-3 steps between x = 0.6 m and ``length`` - 0.4 m, each of U(rise) [m], yawed by
    U(-max_yaw_deg, max_yaw_deg) [deg] so the legs meet them one at a time; a flight goes all up or
    all down (down: the robot starts on the top platform, at z = 0). Steps are boxes 4 m wide, on a floor."""
    rng = _rng("steps", seed)
    n = int(rng.integers(1, 4))
    xs = np.sort(rng.uniform(0.6, length - 0.4, size=n))
    rises = rng.uniform(*rise, size=n)
    yaws = np.radians(rng.uniform(-max_yaw_deg, max_yaw_deg, size=n))
    up = bool(rng.integers(0, 2))
    base = 0.0 if up else -float(rises.sum())  # the start is at z = 0 either way (a down flight sinks)
    t = Terrain.flat(base)
    far = 4.0  # [m] each box reaches this far beyond its edge (past the route's end and start)
    for k in range(n):
        # Up: step k is the solid from edge k onwards, as tall as the rises up to k.
        # Down: the solid up to edge k, as tall as the rises from k on (union = falling stairs).
        top = float(rises[: k + 1].sum()) if up else float(rises[k:].sum())
        c, s = math.cos(yaws[k]), math.sin(yaws[k])
        sign = 1.0 if up else -1.0
        cx, cy = xs[k] + sign * far * c, sign * far * s
        t = t.with_box((cx, cy, base + 0.5 * top), (far, 2.0, 0.5 * top), float(yaws[k]))
    return TerrainDraw("steps", int(seed), t, {"steps": float(n), "up": float(up), "total_rise_m": float(rises.sum()),
                                               "first_edge_m": float(xs[0])})


GENERATORS: dict[str, Any] = {"boards": boards, "slope": slope, "heightfield": heightfield, "steps": steps}


def generate(family: str, seed: int, **kw: Any) -> TerrainDraw:
    """The terrain of ``family`` for ``seed`` (an integer >= 0); ``kw`` overrides the family's ranges."""
    if family not in GENERATORS:
        raise v.ConfigError(f"terrain family = {family!r} is unknown; allowed: {', '.join(FAMILIES)}")
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise v.ConfigError(f"seed = {seed!r} must be an integer >= 0")
    out: TerrainDraw = GENERATORS[family](int(seed), **kw)
    return out


__all__ = ["FAMILIES", "GENERATORS", "TerrainDraw", "generate", "smooth_noise"]
