"""Robot description: leg directions, stroke, actuators, mass and inertia (paper Sec. 2, Tables 1-2).

Conventions (see docs/model.md):
- body frame at the centre of mass, axes along the principal axes of inertia;
- ``leg_length`` is the distance from the centre to the outermost point of a foot [m], so a robot with
  every leg in has diameter ``2 * leg_length_min`` (the paper's 411.84 mm); the foot sphere's centre
  sits at ``leg_length - foot_radius`` along the leg direction.

C++ twin: cpp/include/echinus/robot.hpp (the core's Robot).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import defaults as D
from echinus.util import validation as v
from echinus.util.files import write_text
from echinus.util.quat import rotation_between

GOLDEN = (1.0 + math.sqrt(5.0)) / 2.0


# Paper Tables 1-2 and Sec. 2.1: [robot] of the packaged echinus/data/defaults.toml (the one source; the
# firmware's robot_config.h and echinus/defaults.hpp are generated from it by tools/gen_defaults.py).
PAPER_LEG_MIN: float = D.ROBOT["leg_length_min"]  # [m]


PAPER_LEG_MAX: float = D.ROBOT["leg_length_max"]  # [m]


PAPER_LEG_SPEED: float = D.ROBOT["leg_speed"]  # [m/s] at the foot


PAPER_FORCE: float = D.ROBOT["force_limit"]  # [N]


PAPER_MASS: float = D.ROBOT["mass"]  # [kg]

MAX_LEGS = 1024  # legs of a robot: a preset of 10**7 legs is refused before its arrays are allocated


PAPER_LEG_MASS: float = D.ROBOT["leg_mass"]  # [kg]


PAPER_FOOT_RADIUS: float = D.ROBOT["foot_radius"]  # [m] a rubber cap; our choice, see docs/model.md


def icosahedron_vertices() -> NDArray[np.float64]:
    """The 12 unit vertex directions of an icosahedron = the face normals of a dodecahedron.

    Rotated so that three of them (one icosahedron face) point symmetrically downwards, each at
    37.38 deg from -z: the robot then rests on three legs in its reset posture.
    """
    p = GOLDEN
    raw = []
    for a in (-1.0, 1.0):
        for b in (-p, p):
            raw += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    d = np.array(raw, dtype=np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return _face_down(d)


def truncated_icosahedron_face_normals() -> NDArray[np.float64]:
    """32 unit directions: 12 pentagon centres (icosahedron vertices) + 20 hexagon centres
    (dodecahedron vertices), as on Nozaki et al.'s 32-legged robot."""
    p = GOLDEN
    ico = []
    for a in (-1.0, 1.0):
        for b in (-p, p):
            ico += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    dod: list[tuple[float, float, float]] = []
    for sx in (-1.0, 1.0):
        for sy in (-1.0, 1.0):
            for sz in (-1.0, 1.0):
                dod.append((sx, sy, sz))
    # The dual of the icosahedron above: cyclic permutations of (0, +-phi, +-1/phi).
    for a in (-1.0 / p, 1.0 / p):
        for b in (-p, p):
            dod += [(0.0, b, a), (b, a, 0.0), (a, 0.0, b)]
    d = np.array(ico + dod, dtype=np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d


def fibonacci_directions(n: int) -> NDArray[np.float64]:
    """n nearly uniform unit directions on the sphere (golden-angle spiral)."""
    i = np.arange(n, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def _face_down(d: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotate directions so that the centroid of one icosahedron face points along -z."""
    # An icosahedron face: three mutually nearest vertices.
    dots = d @ d.T
    i = 0
    nearest = [int(j) for j in np.argsort(-dots[i])[1:6]]
    j = nearest[0]
    k = next(k for k in nearest[1:] if dots[j, k] > 0.4)
    c = d[i] + d[j] + d[k]
    c /= np.linalg.norm(c)
    return d @ rotation_between(c, np.array([0.0, 0.0, -1.0])).T


def radial_legs_inertia(
    n_legs: int, leg_mass: float, r_inner: float, r_outer: float, hub_mass: float, hub_radius: float
) -> float:
    """Isotropic moment of inertia [kg m^2] of n uniform rods on uniformly spread directions plus a
    solid hub sphere. For directions spread evenly, the sum of squared distances to any axis through
    the centre is 2/3 of the sum of squared radii, so J is the same about every axis (Eq. 5)."""
    r2 = (r_outer**3 - r_inner**3) / (3.0 * (r_outer - r_inner))  # mean r^2 along one rod
    return n_legs * leg_mass * r2 * 2.0 / 3.0 + 0.4 * hub_mass * hub_radius**2


@dataclass(frozen=True, eq=False)
class RobotSpec:
    """A radial-skeleton robot. Validated on construction; all units SI.

    Attributes:
        leg_directions: (N, 3) unit vectors of the legs in the body frame.
        leg_length_min, leg_length_max: foot-tip distance from the centre at the stroke ends [m].
        foot_radius: radius of the spherical foot shell r_s [m] (Eq. 6).
        leg_speed: maximum leg extension speed v at the foot [m/s] (Eq. 19).
        force_limit: axial load above which a leg cannot extend (stalls) [N].
        backdrive_force: axial load above which a leg is pushed back in [N].
        backdrive_damping: retraction speed per newton of load above ``backdrive_force`` [N s/m].
        mass: total mass m [kg] (Eq. 2).
        inertia: principal moments (J_x, J_y, J_z) [kg m^2] (Eq. 4; equal values give Eq. 5).
        name: a label written into outputs.
    """

    leg_directions: NDArray[np.float64]
    leg_length_min: float = PAPER_LEG_MIN
    leg_length_max: float = PAPER_LEG_MAX
    foot_radius: float = PAPER_FOOT_RADIUS
    leg_speed: float = PAPER_LEG_SPEED
    force_limit: float = PAPER_FORCE
    backdrive_force: float = PAPER_FORCE
    backdrive_damping: float = PAPER_FORCE / PAPER_LEG_SPEED
    mass: float = PAPER_MASS
    inertia: NDArray[np.float64] = field(default_factory=lambda: np.full(3, 0.02))
    name: str = "custom"

    def __post_init__(self) -> None:
        self._validate(None)

    def _validate(self, source: str | None) -> None:
        k = (lambda name: f"robot.{name}") if source else (lambda name: name)
        d = v.matrix(self.leg_directions, k("leg_directions"), 3, source)
        if not 3 <= d.shape[0] <= MAX_LEGS:
            raise v.ConfigError(
                f"{v.where(source, 'leg_directions')} has {d.shape[0]} legs; the allowed range is [3, {MAX_LEGS}]"
            )
        norms = np.linalg.norm(d, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            i = int(np.argmax(np.abs(norms - 1.0)))
            raise v.ConfigError(
                f"{v.where(source, f'leg_directions[{i}]')} = {d[i].tolist()} has norm {norms[i]:.6g};"
                " unit vectors are required (within 1e-6)"
            )
        object.__setattr__(self, "leg_directions", np.ascontiguousarray(d / norms[:, None]))
        self.leg_directions.setflags(write=False)
        lo = v.positive(self.leg_length_min, k("leg_length_min"), source, "m")
        hi = v.in_range(self.leg_length_max, k("leg_length_max"), lo, None, lo_open=True, source=source, unit="m")
        v.in_range(self.foot_radius, k("foot_radius"), 0.0, lo, lo_open=True, hi_open=True, source=source, unit="m")
        v.positive(self.leg_speed, k("leg_speed"), source, "m/s")
        v.positive(self.force_limit, k("force_limit"), source, "N")
        v.positive(self.backdrive_force, k("backdrive_force"), source, "N")
        v.positive(self.backdrive_damping, k("backdrive_damping"), source, "N s/m")
        v.positive(self.mass, k("mass"), source, "kg")
        j = v.vector(self.inertia, k("inertia"), 3, source)
        for axis, val in zip("xyz", j, strict=True):
            v.positive(val, k(f"inertia.J{axis}"), source, "kg m^2")
        # Principal moments of a rigid body obey the triangle inequality.
        if j[0] + j[1] < j[2] * (1 - 1e-9) or j[1] + j[2] < j[0] * (1 - 1e-9) or j[0] + j[2] < j[1] * (1 - 1e-9):
            raise v.ConfigError(
                f"{v.where(source, 'inertia')} = {j.tolist()} violates J_a + J_b >= J_c (not a rigid body)"
            )
        object.__setattr__(self, "inertia", j)
        _ = hi

    # ----------------------------------------------------------------- derived
    @property
    def n_legs(self) -> int:
        return int(self.leg_directions.shape[0])

    @property
    def stroke(self) -> float:
        """Leg stroke [m]."""
        return self.leg_length_max - self.leg_length_min

    @property
    def radius(self) -> float:
        """Radius of the robot with all legs in [m] (the default tracker lookahead)."""
        return self.leg_length_min

    @property
    def isotropic(self) -> bool:
        return bool(np.ptp(self.inertia) <= 1e-12 * float(np.max(self.inertia)))

    def foot_centres(self, leg_lengths: NDArray[np.float64]) -> NDArray[np.float64]:
        """Foot sphere centres in the body frame [m] for the given leg lengths."""
        L = np.asarray(leg_lengths, dtype=np.float64)
        return self.leg_directions * (L - self.foot_radius)[:, None]

    def rest_height(self, orientation_matrix: NDArray[np.float64] | None = None) -> float:
        """Height of the centre above flat ground with every leg retracted, ignoring overlap [m]:
        the lowest point of the lowest foot sphere touches z = 0."""
        d = self.leg_directions
        if orientation_matrix is not None:
            d = d @ np.asarray(orientation_matrix).T
        down = -d[:, 2]
        r = self.foot_radius
        return float(np.max((self.leg_length_min - r) * down) + r)

    # ----------------------------------------------------------------- presets
    @classmethod
    def paper12(cls) -> RobotSpec:
        """The prototype of Yang et al.: 12 legs on dodecahedron face normals (Tables 1-2).

        Inertia: 12 leg mechanisms of 144.2 g modelled as uniform rods from 0.03 m to the retracted
        foot (0.206 m), plus the 89.2 g hub as a 0.05 m sphere: J = 0.0199 kg m^2 about every axis.
        """
        hub = PAPER_MASS - 12 * PAPER_LEG_MASS
        j = radial_legs_inertia(12, PAPER_LEG_MASS, 0.03, PAPER_LEG_MIN, hub, 0.05)
        return cls(leg_directions=icosahedron_vertices(), inertia=np.full(3, j), name="paper12")

    @classmethod
    def nozaki32(cls) -> RobotSpec:
        """32 legs on the face centres of a truncated icosahedron (Nozaki et al. 2018's layout),
        with the paper's leg mechanism and the same total leg mass spread over 32 legs."""
        leg_mass = 12 * PAPER_LEG_MASS / 32
        hub = PAPER_MASS - 12 * PAPER_LEG_MASS
        j = radial_legs_inertia(32, leg_mass, 0.03, PAPER_LEG_MIN, hub, 0.05)
        d = truncated_icosahedron_face_normals()
        return cls(leg_directions=d, inertia=np.full(3, j), name="nozaki32")

    @classmethod
    def fibonacci(cls, n: int, **overrides: Any) -> RobotSpec:
        """n legs (n >= 6) on a golden-angle spiral, with the paper's legs and total mass."""
        if int(n) != n or not 6 <= n <= MAX_LEGS:
            raise v.ConfigError(f"fibonacci: n = {n!r} is outside the allowed range [6, {MAX_LEGS}] (an integer)")
        n = int(n)
        leg_mass = 12 * PAPER_LEG_MASS / n
        hub = PAPER_MASS - 12 * PAPER_LEG_MASS
        j = radial_legs_inertia(n, leg_mass, 0.03, PAPER_LEG_MIN, hub, 0.05)
        kw: dict[str, Any] = dict(leg_directions=fibonacci_directions(n), inertia=np.full(3, j), name=f"fibonacci{n}")
        kw.update(overrides)
        return cls(**kw)

    @classmethod
    def preset(cls, name: str) -> RobotSpec:
        """A preset by name: ``paper12``, ``nozaki32`` or ``fibonacciN`` (N >= 6)."""
        if name == "paper12":
            return cls.paper12()
        if name == "nozaki32":
            return cls.nozaki32()
        if name.startswith("fibonacci") and name[9:].isdigit():
            return cls.fibonacci(int(name[9:]))
        raise v.ConfigError(f"robot preset = {name!r} is unknown; allowed: paper12, nozaki32, fibonacciN "
                            f"(6 <= N <= {MAX_LEGS})")

    # ----------------------------------------------------------------- files
    _KEYS = {
        "name", "preset", "leg_directions", "leg_length_min", "leg_length_max", "foot_radius",
        "leg_speed", "force_limit", "backdrive_force", "backdrive_damping", "mass", "inertia",
    }

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "leg_length_min": self.leg_length_min,
            "leg_length_max": self.leg_length_max,
            "foot_radius": self.foot_radius,
            "leg_speed": self.leg_speed,
            "force_limit": self.force_limit,
            "backdrive_force": self.backdrive_force,
            "backdrive_damping": self.backdrive_damping,
            "mass": self.mass,
            "inertia": [float(x) for x in self.inertia],
            "leg_directions": [[float(x) for x in row] for row in self.leg_directions],
        }

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> RobotSpec:
        """Build from a TOML table; ``preset = "paper12"`` starts from a preset and overrides keys."""
        v.known_keys(table, cls._KEYS, "robot", source)
        t = dict(table)
        base: dict[str, Any] = {}
        if "preset" in t:
            try:
                base = cls.preset(str(t.pop("preset"))).to_dict()
            except v.ConfigError as e:
                raise v.ConfigError(f"{v.where(source, 'robot.preset')}: {e}") from None
        base.update(t)
        if "leg_directions" not in base:
            raise v.ConfigError(f"{v.where(source, 'robot')}: needs 'leg_directions' or 'preset'")
        if "inertia" in base and np.ndim(base["inertia"]) == 0:
            base["inertia"] = [base["inertia"]] * 3
        try:
            spec = cls.__new__(cls)
            for k, val in {**_defaults(), **base}.items():
                object.__setattr__(spec, k, val)
            spec._validate(source)
        except v.ConfigError:
            raise
        return spec

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> RobotSpec:
        """Load ``[robot]`` (or a top-level table) from a TOML file."""
        data = v.load_toml(path, "robot file")
        return cls.from_dict(data.get("robot", data), source=str(path))

    def to_toml(self, path: str | os.PathLike[str]) -> None:
        import tomli_w

        write_text(path, tomli_w.dumps({"robot": self.to_dict()}))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, RobotSpec):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __repr__(self) -> str:
        return (
            f"RobotSpec(name={self.name!r}, n_legs={self.n_legs}, leg_length=[{self.leg_length_min:g}, "
            f"{self.leg_length_max:g}] m, leg_speed={self.leg_speed:g} m/s, mass={self.mass:g} kg)"
        )


def _defaults() -> dict[str, Any]:
    return {
        "leg_length_min": PAPER_LEG_MIN,
        "leg_length_max": PAPER_LEG_MAX,
        "foot_radius": PAPER_FOOT_RADIUS,
        "leg_speed": PAPER_LEG_SPEED,
        "force_limit": PAPER_FORCE,
        "backdrive_force": PAPER_FORCE,
        "backdrive_damping": PAPER_FORCE / PAPER_LEG_SPEED,
        "mass": PAPER_MASS,
        "inertia": [0.02, 0.02, 0.02],
        "name": "custom",
    }
