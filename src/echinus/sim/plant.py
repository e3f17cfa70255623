"""The Plant protocol: what a controller loop needs from a plant, and the argument checks every plant shares.

A plant is what the loops of Fig. 7 drive (echinus.control.loop, .reference, .engine; echinus.envs;
echinus.sim.faults and the events of echinus.control.events). Three implement it: the echinus
``World`` (sim/world.py, and ``SimPlant`` on it), ``MujocoWorld`` (sim/mujoco_world.py) and the SIL plant
``SilPlant`` (hw/sil_plant.py: the robot's firmware on simavr between the commands and the simulated
legs). tests/test_plant.py checks all three against this one definition.

Conventions (docs/architecture.md, "The Plant protocol"): SI units; position and velocity of the centre
of mass in the world frame, orientation a (w, x, y, z) unit quaternion body -> world, angular velocity
in the BODY frame; leg lengths are foot-tip distances from the centre, + = extend. ``reset``,
``step`` and ``set_leg_fault`` check their arguments with the functions below, so that every plant
refuses the same bad input with the same ``ConfigError``.

C++ twin: cpp/include/echinus/plant.hpp (the compiled loop's Plant interface).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.util import validation as v

if TYPE_CHECKING:
    from echinus.sim.world import State

MAX_STEPS = 2**28
"""Most steps one ``step`` call may take (the compiled core's limit; about 37 h simulated at DEFAULT_DT)."""


@runtime_checkable
class Plant(Protocol):
    """A plant a controller loop can drive. Only what the loops use is here (``copy``, ``rollout``,
    ``run_gait``, ``set_leg_gains``, ``energy`` are extras some plants have, looked up where used)."""

    robot: RobotSpec
    """The robot: leg count, directions (body frame), stroke [m], full speed [m/s], force limit [N]."""
    dt: float
    """The integrator's time step [s]: ``step(u, n)`` advances n * dt."""

    def reset(self, position: Sequence[float] | None = None,
              orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
              leg_lengths: Sequence[float] | NDArray[np.float64] | None = None,
              velocity: Sequence[float] = (0.0, 0.0, 0.0),
              angular_velocity: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Place the robot and restart time from 0. position [m] (default ``robot.rest_height()`` above
        the origin: resting on three retracted legs on flat ground), orientation (w, x, y, z) body ->
        world, leg_lengths [m] within the stroke (default all retracted), velocity [m/s] world frame,
        angular_velocity [rad/s] body frame (``check_reset``)."""

    def step(self, leg_speeds: Sequence[float] | NDArray[np.float64], n: int = 1) -> None:
        """Advance n steps of dt holding the commanded leg speeds (N,) [m/s] (+ = extend, clamped to
        +-robot.leg_speed; ``check_step``)."""

    @property
    def state(self) -> State:
        """The state now (``echinus.sim.world.State``): time [s]; position (3,) [m] and velocity (3,)
        [m/s], world; orientation (4,) (w, x, y, z) body -> world; angular_velocity (3,) [rad/s], body;
        leg_lengths, leg_rates (N,) [m, m/s]; contact_forces (N, 3) [N] world; leg_loads (N,) [N]
        (compression along each leg)."""

    @property
    def time(self) -> float:
        """[s] since the last reset."""

    def set_leg_fault(self, leg: int, factor: float, force_limit: float) -> None:
        """A leg fault (echinus.sim.faults): leg moves at factor [0, 1] x its command and stalls above
        force_limit [N]; (1, robot.force_limit) is healthy. Kept across reset() (``check_leg_fault``)."""

    def set_external_wrench(self, force: Sequence[float] = (0, 0, 0), torque: Sequence[float] = (0, 0, 0)) -> None:
        """A force [N] at the centre and a torque [N m], world frame, held until changed (a push event)."""

    def apply_impulse(self, impulse: Sequence[float], angular_impulse: Sequence[float] = (0, 0, 0)) -> None:
        """An instantaneous push: linear impulse [N s] at the centre, angular impulse [N m s], world frame."""


def check_reset(
    robot: RobotSpec,
    position: Sequence[float] | None,
    orientation: Sequence[float] | NDArray[np.float64],
    leg_lengths: Sequence[float] | NDArray[np.float64] | None,
    velocity: Sequence[float],
    angular_velocity: Sequence[float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.float64],
           NDArray[np.float64]]:
    """``Plant.reset``'s arguments checked, for every plant alike: (position, unit quaternion, leg lengths
    or None for all retracted, velocity, angular velocity). position None is the resting default."""
    pos = v.vector(default_position(robot) if position is None else position, "position", 3)
    q = v.unit_quaternion(orientation, "orientation")
    vel = v.vector(velocity, "velocity", 3)
    om = v.vector(angular_velocity, "angular_velocity", 3)
    legs = None
    if leg_lengths is not None:
        legs = v.leg_lengths(leg_lengths, robot.n_legs, robot.leg_length_min, robot.leg_length_max)
    return pos, q, legs, vel, om


def default_position(robot: RobotSpec) -> tuple[float, float, float]:
    """Resting on three retracted legs at the origin of flat ground (``RobotSpec.rest_height``)."""
    return (0.0, 0.0, robot.rest_height())


def check_step(n_legs: int, leg_speeds: Any, n: Any) -> tuple[NDArray[np.float64], int]:
    """``Plant.step``'s arguments checked: (C-ordered float64 (N,) speeds [m/s], steps in [0, MAX_STEPS])."""
    u = np.ascontiguousarray(v.vector(leg_speeds, "leg_speeds", n_legs))
    return u, v.integer(n, "n", 0, MAX_STEPS, unit="steps")


def check_leg_fault(robot: RobotSpec, leg: Any, factor: Any, force_limit: Any) -> tuple[int, float, float]:
    """``Plant.set_leg_fault``'s arguments checked: (leg index, speed factor in [0, 1], force limit [N] > 0)."""
    i = v.integer(leg, "leg", 0, robot.n_legs - 1)
    return i, v.in_range(factor, "factor", 0.0, 1.0), v.positive(force_limit, "force_limit", unit="N")


__all__ = ["MAX_STEPS", "Plant", "check_leg_fault", "check_reset", "check_step", "default_position"]
