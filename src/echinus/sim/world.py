"""The simulator's Python face: ``World`` (one robot) and ``BatchWorld`` (many, on all cores).

The step loop runs in C++ (``echinus._core``); call ``step(leg_speeds, n)`` with many steps at a
time, or ``rollout`` for a recorded sequence of commands, so that Python is not paid per step.

C++ twin: cpp/include/echinus/world.hpp (the compiled World and Batch).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim import stability
from echinus.sim.plant import MAX_STEPS, check_leg_fault, check_reset, check_step, default_position
from echinus.util import validation as v

SimulationError = _core.SimulationError


"""Raised when the state goes non-finite; the message names the time and the leg."""


DEFAULT_DT = 5.0e-4  # [s]; see docs/model.md for the dt study


def _typed(value: Any, cls: type, key: str, hint: str) -> Any:
    if not isinstance(value, cls):
        raise TypeError(f"{key} = {v.show(value)} must be a {cls.__name__} ({hint}), not {type(value).__name__}")
    return value


@dataclass(frozen=True)
class State:
    """A snapshot of Eq. (1) plus the legs. Units: m, m/s, rad/s, N, s."""

    time: float
    position: NDArray[np.float64]  # centre of mass, world [m]
    orientation: NDArray[np.float64]  # (w, x, y, z) body -> world
    velocity: NDArray[np.float64]  # world [m/s]
    angular_velocity: NDArray[np.float64]  # body [rad/s]
    leg_lengths: NDArray[np.float64]  # foot-tip distance from the centre [m]
    leg_rates: NDArray[np.float64]  # achieved extension speed [m/s]
    contact_forces: NDArray[np.float64]  # (N, 3) total terrain force on each foot, world [N]
    leg_loads: NDArray[np.float64]  # axial compression of each leg [N]


def _robot_core(spec: RobotSpec) -> Any:
    return _core.Robot(
        np.ascontiguousarray(spec.leg_directions), spec.leg_length_min, spec.leg_length_max, spec.foot_radius,
        spec.leg_speed, spec.force_limit, spec.backdrive_force, spec.backdrive_damping, spec.mass,
        np.ascontiguousarray(spec.inertia),
    )


class World:
    """One robot on a terrain. Not thread-safe: the step releases the GIL, so give each Python thread
    its own World (or use ``BatchWorld``, which steps many on all cores).

    Args:
        robot: the robot (default ``RobotSpec.paper12()``).
        terrain: the ground (default ``Terrain.flat()``).
        contact: contact parameters (default ``ContactParams()``).
        dt: integrator time step [s], in (0, 0.01] and at most ``stability.DT_SAFETY`` x the critical
            step 2 sqrt(m_eff / k) of the contact (sim/stability.py; a stiffer contact needs a smaller dt).
        seed: recorded with the world, and used by plants and sensors built on it.
        gravity: world-frame gravity [m/s^2].
        broad_phase: test only the terrain within reach of the robot (a neighbour list over a static
            grid); False tests every primitive every step. Results are bit-identical either way.
    """

    def __init__(
        self,
        robot: RobotSpec | None = None,
        terrain: Terrain | None = None,
        contact: ContactParams | None = None,
        dt: float = DEFAULT_DT,
        seed: int = 0,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        broad_phase: bool = True,
    ) -> None:
        self.robot = _typed(RobotSpec.paper12() if robot is None else robot, RobotSpec, "robot",
                            "e.g. RobotSpec.preset('paper12')")
        self.terrain = _typed(Terrain.flat() if terrain is None else terrain, Terrain, "terrain", "e.g. Terrain.flat()")
        self.contact = _typed(ContactParams() if contact is None else contact, ContactParams, "contact",
                              "e.g. ContactParams()")
        self.dt = v.in_range(dt, "dt", 0.0, 0.01, lo_open=True, unit="s")
        stability.check_dt(self.dt, self.robot, self.contact)
        self.seed = v.seed(seed)
        self.gravity = v.vector(gravity, "gravity", 3)
        if len(self.terrain) == 0:
            raise v.ConfigError("terrain has no primitives")
        self.broad_phase = bool(broad_phase)
        self._wrench = False
        # the energy budget's constants (sim/stability.py), once: robot and gravity do not change
        self._power2 = 2.0 * stability.actuator_power(self.robot)
        self._slack = stability.slack(self.robot, self.gravity)
        self._w = _core.World(_robot_core(self.robot), self.terrain._to_core(), self.contact._to_core(), self.dt,
                              self.gravity, self.broad_phase)
        self._in_init = True  # the default placement is checked at the first step, if not replaced
        self.reset()
        self._in_init = False

    # ------------------------------------------------------------------ state
    def default_position(self) -> tuple[float, float, float]:
        """Resting on three retracted legs at the origin of flat ground (less the static overlap)."""
        return default_position(self.robot)

    def reset(
        self,
        position: Sequence[float] | None = None,
        orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        leg_lengths: Sequence[float] | NDArray[np.float64] | None = None,
        velocity: Sequence[float] = (0.0, 0.0, 0.0),
        angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Place the robot; time, contact history and loads restart from zero.

        position [m] (default: resting on flat ground), orientation (w, x, y, z) unit quaternion,
        leg_lengths [m] within the stroke (default all retracted), velocity [m/s] world frame,
        angular_velocity [rad/s] body frame. A start inside the terrain is refused (sim/stability.py).
        """
        pos, q, legs, vel, om = check_reset(self.robot, self.default_position() if position is None else position,
                                            orientation, leg_lengths, velocity, angular_velocity)
        self._w.reset(pos, q, legs, vel, om)
        self._start_checked = not self._in_init
        if self._start_checked:
            stability.check_start(self)
        self._speed0 = (float(np.linalg.norm(vel)), float(np.linalg.norm(om)))
        self._rebase()

    # ------------------------------------------------------- energy balance
    def _rebase(self) -> None:
        self._e_ref, self._t_ref = self.energy(), self.time

    def _run(self, call: Any, *args: Any) -> Any:
        """A compiled call, then the energy balance (sim/stability.py): a blow-up is a SimulationError."""
        if not self._start_checked:
            stability.check_start(self)
            self._start_checked = True
        speed, spin = self._w.motion()
        why = stability.fast_start_message(self, speed, spin, initial=self.time == 0.0)
        if why is not None:
            raise SimulationError(why)
        try:
            out = call(*args)
        except SimulationError as e:
            why = stability.fast_start_message(self, *self._speed0, initial=True)
            if why is not None:
                raise SimulationError(f"{e}".split(";")[0] + f"; {why}") from None
            raise
        if self._wrench:  # an external wrench does work the budget does not bound: re-base instead
            self._rebase()
            return out
        elapsed = self.time - self._t_ref
        allowed = self._e_ref + self._power2 * elapsed + self._slack
        energy = self.energy()
        if not energy <= allowed:
            raise SimulationError(stability.blow_up_message(self, energy, allowed, elapsed))
        return out

    def step(self, leg_speeds: Sequence[float] | NDArray[np.float64], n: int = 1) -> None:
        """Advance n steps of dt holding the commanded leg speeds [m/s] (clamped to +-leg_speed)."""
        u = leg_speeds
        # Fast path for the usual call (a C-ordered float64 (N,) array, an int n): the core checks
        # finiteness and the full checks run only to name what is wrong (~8 us of Python saved a call).
        if not (type(u) is np.ndarray and u.dtype == np.float64 and u.shape == (self.robot.n_legs,)
                and u.flags.c_contiguous and type(n) is int and 0 <= n <= MAX_STEPS):
            u, n = check_step(self.robot.n_legs, u, n)
        if not self._run(self._w.step, u, n):
            self._speeds(u)  # names the entry that is not finite
            raise v.ConfigError("leg_speeds must be finite")  # not reached

    def rollout(self, commands: Any, substeps: int = 1) -> dict[str, NDArray[np.float64]]:
        """Apply each row of ``commands`` (T, N) [m/s] for ``substeps`` steps and record the state after
        each row: time, position, orientation, velocity, angular_velocity, leg_lengths, leg_loads,
        contact_forces. The loop stays in C++."""
        c = v.matrix(commands, "commands", self.robot.n_legs)
        k = v.integer(substeps, "substeps", 1, MAX_STEPS, unit="steps")
        out: dict[str, NDArray[np.float64]] = self._run(self._w.rollout, np.ascontiguousarray(c), k)
        return out

    def _speeds(self, leg_speeds: Any) -> NDArray[np.float64]:
        return np.ascontiguousarray(v.vector(leg_speeds, "leg_speeds", self.robot.n_legs))

    @property
    def state(self) -> State:
        w = self._w
        return State(
            time=float(w.time), position=w.position, orientation=w.orientation, velocity=w.velocity,
            angular_velocity=w.angular_velocity, leg_lengths=w.leg_lengths, leg_rates=w.leg_rates,
            contact_forces=w.contact_forces, leg_loads=w.leg_loads,
        )

    @property
    def time(self) -> float:
        return float(self._w.time)

    def energy(self) -> float:
        """Kinetic + gravitational + stored contact-spring energy [J]."""
        return float(self._w.energy())

    # ------------------------------------------------------------ actuators
    def set_leg_gains(self, gains: Sequence[float] | NDArray[np.float64]) -> None:
        """Per-leg actuator gains [-]: leg i moves at gains[i] times its command, still clamped to
        +-leg_speed (motors that are not all alike). Kept across reset()."""
        g = v.vector(gains, "leg_gains", self.robot.n_legs)
        if np.any(g < 0):
            i = int(np.flatnonzero(g < 0)[0])
            raise v.ConfigError(f"leg_gains[{i}] = {g[i]:g} is outside the allowed range [0, inf)")
        self._w.set_leg_gains(np.ascontiguousarray(g))

    @property
    def leg_gains(self) -> NDArray[np.float64]:
        return np.asarray(self._w.leg_gains)

    def set_leg_fault(self, leg: int, factor: float, force_limit: float) -> None:
        """A leg fault (echinus.sim.faults): leg moves at factor [0, 1] x its gain x its command and
        stalls above force_limit [N]; (1, robot.force_limit) is healthy. Kept across reset()."""
        self._w.set_leg_fault(*check_leg_fault(self.robot, leg, factor, force_limit))

    def run_gait(
        self, state: Any, params: Any, heading: float, steps_per_tick: int, ticks: int,
        attitude_error: NDArray[np.float64] | None = None,
    ) -> dict[str, NDArray[np.float64]]:
        """The gait law (gait.hpp) closed around this world in C++ for ``ticks`` control ticks of
        ``steps_per_tick`` steps, at a fixed ``heading`` [rad]. ``state`` is an ``_core.GaitState``
        (updated in place), ``params`` an ``_core.GaitParams``; ``attitude_error`` (ticks, 8) are the
        IMU's left and right error quaternions per tick (the law sees l * q_true * r). Returns per-tick time, position,
        orientation, leg_lengths and the commands applied."""
        err = None if attitude_error is None else np.ascontiguousarray(attitude_error, dtype=np.float64)
        out: dict[str, NDArray[np.float64]] = self._run(
            self._w.run_gait, state, params, np.ascontiguousarray(self.robot.leg_directions), float(heading),
            v.integer(steps_per_tick, "steps_per_tick", 1, MAX_STEPS), v.integer(ticks, "ticks", 0, MAX_STEPS), err)
        return out

    # ------------------------------------------------------------ disturbances
    def set_external_wrench(self, force: Sequence[float] = (0, 0, 0), torque: Sequence[float] = (0, 0, 0)) -> None:
        """A force [N] at the centre and a torque [N m], world frame, held until changed."""
        f, t = v.vector(force, "force", 3), v.vector(torque, "torque", 3)
        self._w.set_external_wrench(f, t)
        self._wrench = bool(np.any(f) or np.any(t))
        self._rebase()

    def apply_impulse(self, impulse: Sequence[float], angular_impulse: Sequence[float] = (0, 0, 0)) -> None:
        """An instantaneous push: linear impulse [N s] at the centre, angular impulse [N m s], world frame."""
        e0 = self.energy()
        self._w.apply_impulse(v.vector(impulse, "impulse", 3), v.vector(angular_impulse, "angular_impulse", 3))
        self._e_ref += max(0.0, self.energy() - e0)  # the push's work is supplied from outside

    def copy(self) -> World:
        """An independent world in the same state (contact history included)."""
        other = copy.copy(self)
        other._w = copy.copy(self._w)
        return other

    def __repr__(self) -> str:
        return f"World({self.robot!r}, {self.terrain!r}, dt={self.dt:g} s, t={self.time:.3f} s)"


class BatchWorld:
    """Many independent worlds (same leg count) stepped together in C++ across threads.

    World i evolves exactly as the single World it was made from would (bit-identical).
    """

    def __init__(self, worlds: Sequence[World], threads: int = 0) -> None:
        if len(worlds) == 0:
            raise v.ConfigError("BatchWorld needs at least one world")
        n = worlds[0].robot.n_legs
        for i, w in enumerate(worlds):
            if w.robot.n_legs != n:
                raise v.ConfigError(f"worlds[{i}] has {w.robot.n_legs} legs; all worlds need {n}")
        if isinstance(threads, bool) or int(threads) != threads or threads < 0:
            raise v.ConfigError(f"threads = {threads!r} is outside the allowed range [0, inf) (0 = all cores)")
        self.threads = int(threads)
        self._templates = [w.copy() for w in worlds]
        self._b = _core.Batch([w._w for w in worlds])
        self.n_legs = n

    @classmethod
    def replicate(cls, world: World, count: int, threads: int = 0) -> BatchWorld:
        return cls([world] * int(count), threads)

    def __len__(self) -> int:
        return int(self._b.size)

    def step(self, leg_speeds: Any, n: int = 1) -> None:
        """leg_speeds: (B, N) [m/s], or (N,) for all worlds alike; n steps each."""
        u = leg_speeds
        # Fast path for the usual call (a C-ordered float64 (B, N) array, an int n): the core checks
        # finiteness, and the full checks below run only to name what is wrong. It keeps the serial
        # Python part of a two-thread call at ~1 us, not ~5 us of a ~100 us call.
        if not (type(u) is np.ndarray and u.dtype == np.float64 and u.shape == (len(self), self.n_legs)
                and u.flags.c_contiguous and type(n) is int and 0 <= n <= MAX_STEPS):
            u, n = self._checked(u, n)
        if not self._b.step(u, n, self.threads):
            self._checked(u, n)
            raise v.ConfigError("leg_speeds must be finite")  # not reached: _checked names the entry

    def _checked(self, leg_speeds: Any, n: Any) -> tuple[NDArray[np.float64], int]:
        u = np.asarray(leg_speeds, dtype=np.float64)
        if u.ndim == 1:
            u = np.broadcast_to(u, (len(self), self.n_legs))
        u = v.matrix(u, "leg_speeds", self.n_legs)
        if u.shape[0] != len(self):
            raise v.ConfigError(f"leg_speeds has {u.shape[0]} rows; the batch has {len(self)} worlds")
        return np.ascontiguousarray(u), v.integer(n, "n", 0, MAX_STEPS, unit="steps")

    def world(self, i: int) -> World:
        """A copy of world i as a World."""
        w = self._templates[i].copy()
        w._w = self._b.world(int(i))
        return w

    def positions(self) -> NDArray[np.float64]:
        return np.asarray(self._b.positions())

    def orientations(self) -> NDArray[np.float64]:
        return np.asarray(self._b.orientations())

    def leg_lengths(self) -> NDArray[np.float64]:
        """(B, N) [m], without copying the worlds (``world(i)`` copies a whole World)."""
        return np.asarray(self._b.leg_lengths())
