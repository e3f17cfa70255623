"""Checks that a simulation is stable and plausible, as DEM codes make them (docs/model.md, "Stability").

- **Critical time step.** The integrator is semi-implicit (symplectic) Euler with the damper taken at
  the start of the step. For one spring-dashpot contact of stiffness k and damping c on an effective
  mass m_eff (w = sqrt(k / m_eff), zeta = c / (2 sqrt(k m_eff))) its one-step map has trace
  2 - h^2 - 2 zeta h and determinant 1 - 2 zeta h (h = w dt); the Jury test gives stability only for
  h < 2 (sqrt(1 + zeta^2) - zeta): 2 undamped, 1.41 at the default zeta = 0.36, about 1 / zeta for a
  heavily damped contact. That limit is ``critical_dt``. Several stance feet in parallel stiffen the
  contact further and accuracy wants many steps per contact, so, as DEM codes do (Cundall & Strack
  1979; O'Sullivan & Bray 2004 use 0.1-0.3 of the critical step), dt may be at most DT_SAFETY = 0.2
  of it: at the defaults 1.55 ms (3.1 x DEFAULT_DT), and at least 2 pi / (0.2 x 2) = 16 steps per
  contact period. m_eff is one third of the mass (one of three stance feet, as the contact defaults
  assume); the normal (k_n, c_n) and tangential (k_s, c_s) pairs are both checked.
- **Start inside the terrain.** A centre inside a solid, or feet pressed so deep that their stored
  spring energy would throw the robot more than LAUNCH_HEIGHT = 1 m up (m g x 1 m; 17.9 J for paper12),
  is refused at reset: the first steps would fire the robot off the ground. Centimetres pass (a rest
  height placed on a slope presses one foot 3 cm in: 9.3 J at the default k_n).
- **Energy balance.** Mechanical energy (kinetic + gravity + contact springs) can only grow by what
  the actuators supply, at most ``actuator_power`` = n_legs x max(force_limit, backdrive_force) x
  leg_speed, plus pushes and external wrenches. A step call that ends above 2x that budget plus a
  slack of m g L_max is a blow-up (unstable but finite) and raises SimulationError.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from echinus.util import validation as v

DT_SAFETY = 0.2
"""Fraction of the undamped critical step 2 sqrt(m_eff / k) that dt may reach (see the module doc)."""

LAUNCH_HEIGHT = 1.0
"""[m] A start whose pressed-in feet store enough spring energy to throw the robot this high is refused."""

STANCE_FEET = 3
"""Feet sharing the weight in the effective-mass estimate m_eff = mass / STANCE_FEET."""


def critical_dt(robot: Any, contact: Any) -> float:
    """[s] The stability limit 2 (sqrt(1 + zeta^2) - zeta) sqrt(m_eff / k) of the stiffest contact pair."""
    m = float(robot.mass) / STANCE_FEET
    out = math.inf
    for k, c in ((float(contact.k_n), float(contact.c_n)), (float(contact.k_s), float(contact.c_s))):
        if k <= 0.0:
            out = min(out, m / c) if c > 0 else out  # a pure dashpot: h = c dt / m < 1
            continue
        zeta = c / (2.0 * math.sqrt(k * m))
        out = min(out, 2.0 * (math.sqrt(1.0 + zeta * zeta) - zeta) * math.sqrt(m / k))
    return out


def check_dt(dt: float, robot: Any, contact: Any, source: str | None = None) -> None:
    """Refuse a time step above DT_SAFETY x critical_dt, naming the values and the largest safe dt."""
    lim = DT_SAFETY * critical_dt(robot, contact)
    if dt > lim:
        raise v.ConfigError(
            f"{v.where(source, 'dt')} = {dt:g} s is above the stable limit {lim:.3g} s ({DT_SAFETY:g} x the "
            f"critical step of k_n = {contact.k_n:g} N/m, c_n = {contact.c_n:g} N s/m, k_s = {contact.k_s:g} N/m, "
            f"c_s = {contact.c_s:g} N s/m on m_eff = {robot.mass / STANCE_FEET:.3g} kg, sim/stability.py): the "
            f"integrator would blow up; use dt <= {lim:.3g} s or a softer contact")


def actuator_power(robot: Any) -> float:
    """[W] The most power all legs together can put into the robot."""
    return float(robot.n_legs * max(robot.force_limit, robot.backdrive_force) * robot.leg_speed)


def slack(robot: Any, gravity: Any) -> float:
    """[J] Energy allowed beyond the budget: lifting the robot by its own size (integrator error, stance changes)."""
    return float(robot.mass * max(float(np.linalg.norm(gravity)), 1.0) * robot.leg_length_max)


def check_start(world: Any) -> None:
    """Refuse a start inside the terrain (see the module doc). ``world`` is an echinus World after reset."""
    r = world.robot
    s = world.state
    from echinus.util.quat import quat_to_matrix

    R = quat_to_matrix(s.orientation)
    feet = s.position + ((s.leg_lengths - r.foot_radius)[:, None] * r.leg_directions) @ R.T
    d, _ = world.terrain.signed_distance(np.vstack([s.position, feet]))
    pos = tuple(round(float(x), 6) for x in s.position)
    if d[0] < 0:
        raise v.ConfigError(f"position = {pos} m is {-d[0]:.3g} m inside the terrain; start the robot above it")
    depth = r.foot_radius - d[1:]
    worst = int(np.argmax(depth))
    k = max(world.contact.k_n, world.contact.k_s)
    stored = 0.5 * k * float(np.sum(np.clip(depth, 0.0, None) ** 2))
    limit = float(r.mass * max(float(np.linalg.norm(world.gravity)), 1.0) * LAUNCH_HEIGHT)
    if stored > limit:
        raise v.ConfigError(
            f"position = {pos} m presses the feet {depth[worst]:.3g} m into the terrain (foot {worst}): the "
            f"contact springs would hold {stored:.3g} J, enough to throw the robot {stored / limit:.3g} m up "
            f"(more than {LAUNCH_HEIGHT:g} m, {limit:.3g} J); start the robot higher")


def blow_up_message(world: Any, energy: float, allowed: float, elapsed: float) -> str:
    return (f"energy grew to {energy:.4g} J at t = {world.time:.6f} s, more than the actuators can supply "
            f"({allowed:.4g} J allowed after {elapsed:.3g} s at {actuator_power(world.robot):.3g} W): the "
            "simulation is unstable; reduce dt or the contact stiffness k_n")


def fast_start_message(world: Any, speed: float, spin: float, initial: bool) -> str | None:
    """Why a step cannot be taken, or None: a foot would move more than its radius in one step, so the
    contact cannot be resolved (the foot tunnels into the ground)."""
    r = world.robot
    per_step = (speed + spin * r.leg_length_max) * world.dt
    if per_step <= r.foot_radius:
        return None
    what = "the initial velocity" if initial else f"at t = {world.time:.6f} s the velocity"
    fix = ("give a smaller initial velocity" if initial else
           "the simulation is unstable; reduce dt or the contact stiffness k_n")
    return (f"{what} ({speed:.3g} m/s, spin {spin:.3g} rad/s) moves a foot {per_step:.3g} m per step of "
            f"{world.dt:g} s, more than the foot radius {r.foot_radius:g} m: {fix}")
