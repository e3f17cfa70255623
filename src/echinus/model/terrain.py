"""Terrain: infinite planes, oriented boxes and heightfields (signed distance + outward normal).

A terrain is plain data (a list of primitives) so that the same description feeds the echinus core,
MuJoCo (``echinus.sim.mujoco_world``), plots and TOML files. The C++ core evaluates the geometry
(``cpp/include/echinus/terrain.hpp``); ``Terrain.signed_distance`` calls it for inspection.

C++ twin: cpp/include/echinus/terrain.hpp (the compiled primitives and nearest-surface query).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import validation as v
from echinus.util.files import write_text
from echinus.util.quat import quat_to_matrix, rot_z


@dataclass(frozen=True, eq=False)
class Plane:
    """Points x with n . x = offset; solid on the side opposite n. normal is normalised."""

    normal: NDArray[np.float64]
    offset: float = 0.0

    kind = "plane"


@dataclass(frozen=True, eq=False)
class Box:
    """Solid box: centre [m], half extents [m], rotation about z by ``yaw`` [rad], then optional
    full orientation quaternion (w, x, y, z) composed as R = R(orientation) @ Rz(yaw)."""

    center: NDArray[np.float64]
    half_extents: NDArray[np.float64]
    yaw: float = 0.0
    orientation: NDArray[np.float64] = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))

    kind = "box"

    def rotation(self) -> NDArray[np.float64]:
        return quat_to_matrix(self.orientation) @ rot_z(self.yaw)


@dataclass(frozen=True, eq=False)
class Heightfield:
    """Ground z = h(x, y), bilinear between grid samples; ``heights[i, j]`` is at
    (origin_x + i * cell_size, origin_y + j * cell_size). Solid below; no surface outside the grid."""

    heights: NDArray[np.float64]
    cell_size: float
    origin: NDArray[np.float64] = field(default_factory=lambda: np.zeros(2))

    kind = "heightfield"


Primitive = Plane | Box | Heightfield


class Terrain:
    """An immutable collection of primitives. Build with the class methods and ``with_box``."""

    def __init__(self, primitives: list[Primitive] | tuple[Primitive, ...] = ()) -> None:
        self._prims: tuple[Primitive, ...] = tuple(primitives)
        self._core: Any = None  # the core's copy, built on first use (every consumer copies it)

    def __getstate__(self) -> dict[str, Any]:  # pickled without the compiled copy (workers rebuild it)
        return {"_prims": self._prims}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._prims, self._core = state["_prims"], None

    @property
    def primitives(self) -> tuple[Primitive, ...]:
        return self._prims

    def __len__(self) -> int:
        return len(self._prims)

    def __repr__(self) -> str:
        kinds: dict[str, int] = {}
        for p in self._prims:
            kinds[p.kind] = kinds.get(p.kind, 0) + 1
        return f"Terrain({', '.join(f'{n} {k}' for k, n in kinds.items()) or 'empty'})"

    # --------------------------------------------------------------- builders
    @classmethod
    def flat(cls, height: float = 0.0) -> Terrain:
        """Horizontal ground at z = height [m]."""
        return cls.plane((0.0, 0.0, 1.0), height)

    @classmethod
    def plane(cls, normal: Any = (0.0, 0.0, 1.0), offset: float = 0.0) -> Terrain:
        """The half-space below n . x = offset (a slope when n is tilted); n need not be unit."""
        n = v.vector(normal, "normal", 3)
        norm = float(np.linalg.norm(n))
        if norm < 1e-12:
            raise v.ConfigError(f"normal = {n.tolist()} must be non-zero")
        return cls([Plane(n / norm, v.finite(offset, "offset") / norm)])

    @classmethod
    def slope(cls, angle_deg: float, downhill: Any = (1.0, 0.0)) -> Terrain:
        """A plane through the origin tilted by angle_deg, falling along the horizontal ``downhill``."""
        a = math.radians(v.in_range(angle_deg, "angle_deg", 0.0, 90.0, hi_open=True, unit="deg"))
        d = v.vector(downhill, "downhill", 2)
        d = d / np.linalg.norm(d)
        return cls.plane((math.sin(a) * d[0], math.sin(a) * d[1], math.cos(a)), 0.0)

    def with_box(self, center: Any, half_extents: Any, yaw: float = 0.0, orientation: Any = (1, 0, 0, 0)) -> Terrain:
        """A copy with one more solid box (a board, a step, an obstacle)."""
        c = v.vector(center, "center", 3)
        h = v.vector(half_extents, "half_extents", 3)
        for i, hv in enumerate(h):
            v.positive(hv, f"half_extents[{i}]", unit="m")
        q = v.unit_quaternion(orientation, "orientation")
        return Terrain([*self._prims, Box(c, h, v.finite(yaw, "yaw"), q)])

    @classmethod
    def heightfield(cls, heights: Any, cell_size: float, origin: Any = (0.0, 0.0)) -> Terrain:
        h = v.matrix(heights, "heights")
        if h.shape[0] < 2 or h.shape[1] < 2:
            raise v.ConfigError(f"heights has shape {h.shape}; at least (2, 2) samples are required")
        cs = v.positive(cell_size, "cell_size", unit="m")
        return cls([Heightfield(np.ascontiguousarray(h), cs, v.vector(origin, "origin", 2))])

    def with_heightfield(self, heights: Any, cell_size: float, origin: Any = (0.0, 0.0)) -> Terrain:
        return Terrain([*self._prims, *Terrain.heightfield(heights, cell_size, origin).primitives])

    @classmethod
    def boards(
        cls,
        seed: int = 0,
        max_height: float = 0.2,
        *,
        count: int = 24,
        area: tuple[float, float, float, float] = (0.4, 3.6, -1.0, 1.0),
        board_length: tuple[float, float] = (0.3, 0.8),
        board_width: tuple[float, float] = (0.1, 0.3),
        layer_thickness: float = 0.02,
        keep_clear: tuple[float, float, float] | None = (0.0, 0.0, 0.5),
        shrink: tuple[float, float] = (0.7, 0.95),
    ) -> Terrain:
        """Flat ground strewn with piles of wooden boards, like the paper's rough terrain (Sec. 4.3,
        Fig. 12: boards "with a maximum undulation of 50 % of the robot's structural size").

        ``count`` piles, each a stack of boards ``layer_thickness`` [m] thick reaching a height drawn
        uniformly in (0, ``max_height``] [m] (0.2 m = 50 % of the 0.41 m robot). The bottom board gets a
        random centre in ``area`` = (x_min, x_max, y_min, y_max) [m], length, width and yaw; every board
        above is a factor ``shrink`` shorter and narrower, turned by up to 30 deg and shifted within the
        one below, so a pile is a stepped mound, not a wall. Reproducible from ``seed``.
        ``keep_clear`` = (x, y, r) [m]: piles reaching into that circle (the robot's start) are drawn
        again, so a run never starts with a foot inside a board.
        """
        mh = v.positive(max_height, "max_height", unit="m")
        if int(count) != count or count < 0:
            raise v.ConfigError(f"count = {count!r} is outside the allowed range [0, inf) (an integer)")
        rng = np.random.default_rng(v.seed(seed, "terrain.seed"))
        t = cls.flat()
        x0, x1, y0, y1 = (float(a) for a in area)
        for _ in range(int(count)):
            for _attempt in range(100):
                cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
                length, width = rng.uniform(*board_length), rng.uniform(*board_width)
                if keep_clear is None or math.hypot(cx - keep_clear[0], cy - keep_clear[1]) > (
                        keep_clear[2] + 0.5 * math.hypot(length, width)):
                    break
            yaw = rng.uniform(0.0, math.pi)
            layers = max(1, int(math.ceil(rng.uniform(0.0, mh) / layer_thickness)))
            h = 0.5 * layer_thickness
            for k in range(layers):
                t = t.with_box((cx, cy, (k + 0.5) * layer_thickness), (length / 2, width / 2, h), yaw)
                f = rng.uniform(*shrink)
                new_l, new_w = length * f, width * rng.uniform(*shrink)
                # Shift the next board within this one's footprint, along its own axes.
                sx = rng.uniform(-0.5, 0.5) * (length - new_l)
                sy = rng.uniform(-0.5, 0.5) * (width - new_w)
                cx += sx * math.cos(yaw) - sy * math.sin(yaw)
                cy += sx * math.sin(yaw) + sy * math.cos(yaw)
                yaw += math.radians(rng.uniform(-30.0, 30.0))
                length, width = new_l, new_w
        return t

    # --------------------------------------------------------------- queries
    def signed_distance(self, points: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed distance [m] (positive outside every solid) and outward unit normal of the
        nearest surface for each of (M, 3) points, evaluated by the C++ core."""
        from echinus import _core

        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float64)))
        if p.ndim != 2 or p.shape[1] != 3:
            raise v.ConfigError(f"points has shape {p.shape}; expected (M, 3)")
        d, n = _core.terrain_query(self._to_core(), p)
        return np.asarray(d), np.asarray(n)

    def ground_height(self, x: float, y: float, lo: float = -10.0, hi: float = 10.0) -> float:
        """Height [m] of the terrain's top surface at (x, y): where the signed distance of the vertical
        line through it changes sign (bisection; exact to 1 um)."""
        a, b = lo, hi
        if self.signed_distance([[x, y, a]])[0][0] > 0:
            return a
        for _ in range(60):
            m = 0.5 * (a + b)
            if self.signed_distance([[x, y, m]])[0][0] > 0:
                b = m
            else:
                a = m
            if b - a < 1e-6:
                break
        return 0.5 * (a + b)

    def _to_core(self) -> Any:
        """The terrain as the core's Terrain, built once: World, Loop and the queries take it by const
        reference and copy it, so one object serves them all (rebuilding it cost ~15 us a primitive, on
        every World.reset's start check: 0.12 s on 10,000 primitives)."""
        if self._core is None:
            self._core = self._build_core()
        return self._core

    def _build_core(self) -> Any:
        from echinus import _core

        t = _core.Terrain()
        for p in self._prims:
            if isinstance(p, Plane):
                t.add_plane(np.asarray(p.normal, dtype=np.float64), float(p.offset))
            elif isinstance(p, Box):
                t.add_box(np.asarray(p.center, dtype=np.float64), np.asarray(p.half_extents, dtype=np.float64),
                          np.ascontiguousarray(p.rotation()))
            else:
                t.add_heightfield(np.ascontiguousarray(p.heights, dtype=np.float64), float(p.cell_size),
                                  np.asarray(p.origin, dtype=np.float64))
        return t

    # --------------------------------------------------------------- files
    def to_dict(self) -> dict[str, Any]:
        out: dict[str, list[dict[str, Any]]] = {"plane": [], "box": [], "heightfield": []}
        for p in self._prims:
            if isinstance(p, Plane):
                out["plane"].append({"normal": p.normal.tolist(), "offset": float(p.offset)})
            elif isinstance(p, Box):
                out["box"].append({"center": p.center.tolist(), "half_extents": p.half_extents.tolist(),
                                   "yaw": float(p.yaw), "orientation": p.orientation.tolist()})
            else:
                out["heightfield"].append({"heights": p.heights.tolist(), "cell_size": float(p.cell_size),
                                           "origin": p.origin.tolist()})
        return {k: val for k, val in out.items() if val}

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> Terrain:
        """``[[terrain.plane]]``, ``[[terrain.box]]``, ``[[terrain.heightfield]]`` arrays of tables, or
        ``preset = "flat" | "boards"`` (with ``seed``, ``max_height``) or ``slope_deg = 8``."""
        v.known_keys(table, {"plane", "box", "heightfield", "preset", "seed", "max_height", "slope_deg"},
                     "terrain", source)
        try:
            if "preset" in table:
                name = table["preset"]
                if name == "flat":
                    t = cls.flat()
                elif name == "boards":
                    t = cls.boards(v.seed(table.get("seed", 0), "terrain.seed"),
                                   v.positive(table.get("max_height", 0.2), "terrain.max_height", unit="m"))
                else:
                    raise v.ConfigError(f"preset = {name!r} is unknown; allowed: flat, boards")
            elif "slope_deg" in table:
                t = cls.slope(table["slope_deg"])
            else:
                t = cls()
            for key in ("plane", "box", "heightfield"):
                if not isinstance(table.get(key, []), list):
                    raise v.ConfigError(f"terrain.{key} = {v.show(table[key])[:40]} must be an array of tables "
                                        f"([[terrain.{key}]])")
            for i, p in enumerate(table.get("plane", [])):
                v.known_keys(p, {"normal", "offset"}, f"terrain.plane[{i}]", source)
                t = Terrain([*t.primitives, *cls.plane(p.get("normal", (0, 0, 1)), p.get("offset", 0.0)).primitives])
            for i, b in enumerate(table.get("box", [])):
                v.known_keys(b, {"center", "half_extents", "yaw", "orientation"}, f"terrain.box[{i}]", source)
                t = t.with_box(b["center"], b["half_extents"], b.get("yaw", 0.0), b.get("orientation", (1, 0, 0, 0)))
            for i, h in enumerate(table.get("heightfield", [])):
                v.known_keys(h, {"heights", "cell_size", "origin"}, f"terrain.heightfield[{i}]", source)
                t = t.with_heightfield(h["heights"], h["cell_size"], h.get("origin", (0.0, 0.0)))
        except KeyError as e:
            raise v.ConfigError(f"{v.where(source, 'terrain')}: missing key {e}") from None
        except v.ConfigError as e:
            if source and not str(e).startswith(source):
                raise v.ConfigError(f"{source}: terrain: {e}") from None
            raise
        if not t.primitives:
            raise v.ConfigError(f"{v.where(source, 'terrain')}: no primitives")
        return t

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Terrain:
        data = v.load_toml(path, "terrain file")
        return cls.from_dict(data.get("terrain", data), source=str(path))

    def to_toml(self, path: str | os.PathLike[str]) -> None:
        import tomli_w

        write_text(path, tomli_w.dumps({"terrain": self.to_dict()}))

    def bounds_xy(self) -> tuple[float, float, float, float] | None:
        """Horizontal extent of the boxes and heightfields (for plots), or None."""
        pts = []
        for p in self._prims:
            if isinstance(p, Box):
                r = float(np.linalg.norm(p.half_extents[:2]))
                pts += [p.center[:2] - r, p.center[:2] + r]
            elif isinstance(p, Heightfield):
                pts += [p.origin, p.origin + p.cell_size * (np.array(p.heights.shape) - 1)]
        if not pts:
            return None
        a = np.array(pts)
        return float(a[:, 0].min()), float(a[:, 0].max()), float(a[:, 1].min()), float(a[:, 1].max())
