"""Plants behind one interface (Fig. 7): the nominal simulator and a "prototype" stand-in.

A plant is what a controller drives: the ``Plant`` protocol (sim/plant.py: ``reset``, ``step``,
``state``, ``time``, ``robot``, ``dt``, ``set_leg_fault``, pushes). A plant made here is a ``GaitPlant``:
that plus ``run_gait`` (the gait law closed around the plant at IMU rate) and the sensor noise levels it
implies. Controllers never know which plant they drive.

The prototype plant stands in for the real robot *after* the nominal model has been calibrated
against it (the paper fits k_N, C_N and friction to prototype runs, Sec. 3.1): its physical
parameters are drawn per seed around the nominal ones with the residual spread below, times
``spread`` (1 by default; docs/control.md shows how open- and closed-loop accuracy change with it):

| parameter | draw (spread = 1) |
|---|---|
| friction mu_s | nominal x (1 + U(-0.1, 0.1)) |
| contact stiffness k_n (and c_n with it, same restitution) | nominal x exp(U(-ln 1.5, ln 1.5)) |
| per-leg speed | nominal x N(1, 0.02), clipped to 1 +- 0.06 |
| initial yaw | placed by hand: nominal + N(0, 1 deg) |
| IMU noise / drift, camera noise | 2x the nominal sensor figures |

``prototype = K`` separates the robot from its deployment: K draws the physical parameters (mu_s, k_n,
leg gains) and the plant's ``seed`` draws the placement (initial yaw) and, through the run, the sensor
noise. Without it the seed draws both, as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.plant import Plant
from echinus.sim.world import DEFAULT_DT, World
from echinus.util import validation as v
from echinus.util.quat import quat_mul


class GaitPlant(Plant, Protocol):
    """A plant of ``make_plant``: the Plant protocol (sim/plant.py) plus its name, the sensor noise it
    implies and the gait law closed around it at IMU rate (``run_gait``)."""

    kind: str
    noise_scale: float

    def run_gait(self, state: Any, params: Any, heading: float, steps_per_tick: int, ticks: int,
                 attitude_error: NDArray[np.float64] | None = None) -> dict[str, NDArray[np.float64]]: ...


@dataclass
class PrototypeDraw:
    """The parameters one prototype seed drew (written into summaries)."""

    mu_s: float
    k_n: float
    leg_gains: list[float]
    yaw_offset_rad: float
    noise_scale: float = 2.0
    seed: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"mu_s": self.mu_s, "k_n": self.k_n, "leg_gains": self.leg_gains,
                "yaw_offset_deg": math.degrees(self.yaw_offset_rad), "noise_scale": self.noise_scale,
                "seed": self.seed, **self.extra}


def draw_prototype(spec: RobotSpec, contact: ContactParams, seed: int, spread: float = 1.0,
                   deployment: int | None = None) -> PrototypeDraw:
    """Draw a prototype's parameters around the nominal ones; the same seed (and spread) gives the same
    robot. ``spread`` scales every deviation (0 = the nominal robot). ``deployment``: the placement
    (initial yaw) is drawn from this seed instead, so one robot can be deployed many ways."""
    s = v.nonneg(spread, "spread")
    rng = np.random.default_rng([0x70726F74, int(seed)])  # a stream of its own, apart from sensor draws
    mu = contact.mu_s * (1.0 + s * rng.uniform(-0.1, 0.1))
    k_n = contact.k_n * math.exp(s * rng.uniform(-math.log(1.5), math.log(1.5)))
    gains = np.clip(1.0 + s * rng.normal(0.0, 0.02, size=spec.n_legs), 1.0 - 0.06 * s, 1.0 + 0.06 * s)
    yaw = math.radians(s * rng.normal(0.0, 1.0))
    if deployment is not None:  # a stream of its own, so the robot's parameters do not move with it
        yaw = math.radians(s * np.random.default_rng([0x6465706C, int(deployment)]).normal(0.0, 1.0))
    d = PrototypeDraw(mu_s=float(max(mu, 0.0)), k_n=float(k_n), leg_gains=[float(g) for g in gains],
                      yaw_offset_rad=yaw, seed=int(seed))
    d.extra["spread"] = s
    if deployment is not None:
        d.extra["deployment"] = int(deployment)
    return d


def _rescale_contact(c: ContactParams, k_n: float, mu_s: float) -> ContactParams:
    # Keep the damping ratio (hence the restitution) while changing the stiffness.
    f = math.sqrt(k_n / c.k_n)
    return ContactParams(k_n=k_n, c_n=c.c_n * f, k_s=c.k_s * k_n / c.k_n, c_s=c.c_s * f, mu_s=mu_s)


class SimPlant(World):
    """The echinus simulator as a plant. ``kind`` is "nominal" or "prototype"."""

    kind = "nominal"
    noise_scale = 1.0
    draw: PrototypeDraw | None = None
    yaw_offset = 0.0

    def reset(self, position: Any = None, orientation: Any = (1, 0, 0, 0), leg_lengths: Any = None,
              velocity: Any = (0, 0, 0), angular_velocity: Any = (0, 0, 0)) -> None:
        q: Any = np.asarray(orientation, dtype=np.float64)
        if self.yaw_offset:
            h = 0.5 * self.yaw_offset
            qz = np.array([math.cos(h), 0.0, 0.0, math.sin(h)])
            q = quat_mul(qz, v.unit_quaternion(q, "orientation"))
        super().reset(position, q, leg_lengths, velocity, angular_velocity)


def make_plant(
    kind: str = "nominal",
    robot: RobotSpec | None = None,
    terrain: Terrain | None = None,
    contact: ContactParams | None = None,
    dt: float = DEFAULT_DT,
    seed: int = 0,
    spread: float = 1.0,
    prototype: int | None = None,
) -> Any:
    """A plant by name: ``nominal``, ``prototype`` (drawn from ``seed`` with ``spread``; with ``prototype``
    = K the robot is drawn from K and only the placement from ``seed``) or ``mujoco``."""
    robot = robot if robot is not None else RobotSpec.paper12()
    contact = contact if contact is not None else ContactParams()
    if kind == "nominal":
        p = SimPlant(robot, terrain, contact, dt, seed)
        return p
    if kind == "prototype":
        d = draw_prototype(robot, contact, seed if prototype is None else prototype, spread,
                           None if prototype is None else seed)
        fast = RobotSpec(**{**robot.__dict__, "leg_speed": robot.leg_speed * max(d.leg_gains)})
        p = SimPlant(fast, terrain, _rescale_contact(contact, d.k_n, d.mu_s), dt, seed)
        # Gains are relative to the nominal speed the controller commands.
        p.set_leg_gains(np.asarray(d.leg_gains))
        p.kind, p.noise_scale, p.draw, p.yaw_offset = "prototype", d.noise_scale, d, d.yaw_offset_rad
        p.robot_nominal = robot  # type: ignore[attr-defined]
        p.reset()
        return p
    if kind == "mujoco":
        return make_mujoco_plant(robot, terrain, contact, dt, seed)
    raise v.ConfigError(f"plant = {kind!r} is unknown; allowed: nominal, prototype, mujoco")


def make_mujoco_plant(robot: RobotSpec, terrain: Terrain | None, contact: ContactParams, dt: float, seed: int) -> Any:
    """MuJoCo as a plant (``echinus.sim.mujoco_world.MujocoWorld``); its ``run_gait`` is the compiled
    gait ticks of engine.hpp with MuJoCo behind the C++ Plant interface (``_core.run_gait_plant``)."""
    from echinus import _core
    from echinus.sim.mujoco_world import MujocoWorld

    class MujocoPlant(MujocoWorld):
        kind = "mujoco"
        noise_scale = 1.0

        def run_gait(self, state: Any, params: Any, heading: float, steps_per_tick: int, ticks: int,
                     attitude_error: NDArray[np.float64] | None = None) -> dict[str, NDArray[np.float64]]:
            err = None if attitude_error is None else np.ascontiguousarray(attitude_error, dtype=np.float64)
            out: dict[str, NDArray[np.float64]] = _core.run_gait_plant(
                _Adapter(self), state, params, np.ascontiguousarray(self.robot.leg_directions), float(heading),
                steps_per_tick * self.dt, int(steps_per_tick), int(ticks), err)
            return out

    return MujocoPlant(robot, terrain, contact, dt, seed)


class _Adapter:
    """A Python plant as plant.hpp's Plant interface sees it (view = [t, x, y, z, q, legs])."""

    def __init__(self, plant: Any) -> None:
        self.plant = plant

    def step(self, u: NDArray[np.float64], n: int) -> None:
        self.plant.step(u, n)

    def view(self) -> NDArray[np.float64]:
        s = self.plant.state
        return np.ascontiguousarray(np.concatenate([[s.time], s.position, s.orientation, s.leg_lengths]))

    def apply_impulse(self, j: NDArray[np.float64], h: NDArray[np.float64]) -> None:
        self.plant.apply_impulse(j, h)

    def set_external_wrench(self, f: NDArray[np.float64], t: NDArray[np.float64]) -> None:
        self.plant.set_external_wrench(f, t)

    def set_leg_fault(self, leg: int, factor: float, force_limit: float) -> None:
        if not hasattr(self.plant, "set_leg_fault"):
            from echinus.util import validation as v

            raise v.ConfigError(f"plant {type(self.plant).__name__} has no set_leg_fault: it cannot honour leg faults")
        self.plant.set_leg_fault(leg, factor, force_limit)


__all__ = ["GaitPlant", "Plant", "PrototypeDraw", "SimPlant", "draw_prototype", "make_plant"]
