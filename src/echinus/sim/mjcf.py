"""The MJCF model of any ``RobotSpec`` on any ``Terrain`` for MuJoCo, the independent physics
(``echinus.sim.mujoco_world.MujocoWorld`` steps it as a drop-in for ``echinus.World``).

MuJoCo is an optional extra (``pip install 'echinus[mujoco]'``); it is imported only inside the
functions here, so importing this module always works and the first call says how to install it.

The model (one per robot + terrain + contact + dt)
--------------------------------------------------
- ``base``: a free body at the centre of mass with ``mass = spec.mass - N * leg_mass`` (so that the
  whole robot weighs ``spec.mass``) and ``diaginertia = spec.inertia``; a small hub sphere that is
  visual only (it never collides).
- ``leg{i}``: a child body on a slide joint along ``spec.leg_directions[i]`` (body frame), joint
  value ``q_i = leg_length_i - leg_length_min`` with ``range = [0, stroke]``; at its end a sphere
  ``foot{i}`` of radius ``foot_radius`` whose centre sits at ``leg_length - foot_radius`` along the
  leg, so the foot tip is at ``leg_length`` from the centre (echinus' convention).
- ``act{i}``: a ``velocity`` actuator (the command is the leg speed [m/s]), ``ctrlrange = +-leg_speed``,
  ``forcerange = +-force_limit``; ``kv`` [N s/m] is the servo gain.
- Terrain: planes as ``plane`` geoms, boxes as ``box`` geoms (orientation ``R(orientation) Rz(yaw)``),
  heightfields as ``hfield`` assets (see ``_hfield_xml`` for the size/normalisation mapping).
- Only foot-terrain contacts: feet have ``contype=1, conaffinity=0``, terrain ``contype=0,
  conaffinity=1``, the hub and the leg rods ``0, 0`` — feet never touch each other or the body.
- Options: ``timestep = dt``, ``integrator = implicitfast`` (the stiff leg servo damping ``kv`` is
  integrated implicitly), ``cone = elliptic`` by default (``pyramidal`` available).

Leg mass, armature and servo gain (``MjcfOptions``)
---------------------------------------------------
echinus treats the legs as massless and kinematic (a commanded speed, clamped at the stroke ends,
stalled above ``force_limit``). MuJoCo needs inertia on every degree of freedom, so each leg body
gets a small ``leg_mass`` (default 1 g, 0.7 % of the robot in all, taken out of the base) and its
slide joint an ``armature`` (a reflected motor/pulley inertia: it adds inertia to the leg's own
motion without adding weight, and its reaction is not passed to the base, as for massless legs).
The velocity servo force ``kv (u - qdot)`` is clipped to ``+-force_limit``; while clipped MuJoCo
treats it explicitly, and a light leg then chatters (each step changes its speed by
``dt force_limit / armature``, which for 0.02 kg is 1.2 m/s, and the servo never settles). The
chatter stops when that change is no larger than the linear band ``force_limit / kv``, i.e. for
``armature >= kv dt``; the default is ``armature = kv dt`` (time constant of the servo = one step).
``kv = 3000 N s/m`` (default) is the trade-off between the two ways this servo departs from
echinus' exact speed: a loaded leg runs slow by ``F / kv`` (6 N on a stance leg: 2 mm/s, 3.6 % of
the 5.6 cm/s leg speed; a leg commanded 0 in mid-stroke under load creeps back at that rate, while at
the stroke ends, where the paper's gait keeps the legs, the joint limit holds it), and a start from
rest takes ``armature v / force_limit = kv dt v / force_limit`` (6.7 ms at dt = 1 ms, 3.4 ms at
0.5 ms), a reversal twice that. The force range makes the servo stall at ``force_limit`` and yield
above it, which is echinus' behaviour when ``backdrive_force == force_limit`` (the paper's robot).
The stroke ends are joint limits with MuJoCo's stiffest safe reference (``solreflimit = (2 dt, 1)``)
and a high impedance (``limit_impedance = 0.99``): under a 6 N load a retracted leg gives < 0.1 um.

Contact: DEM spring-damper -> MuJoCo soft constraint
----------------------------------------------------
MuJoCo computes a contact force f from a reference acceleration ``aref = -B v - K I r`` (r: signed
distance, negative in penetration; I = impedance d from ``solimp``) and a regulariser
``R = (1 - d) / d * A0`` (``A0``: MuJoCo's constant estimate of the contact's inverse inertia,
``body_invweight0`` of the foot's body; for a contact with the static terrain the other side is 0):
``f = (aref - a1) / R`` where a1 is the constraint acceleration of the step. Written as a force law
on the overlap delta = -r this is::

    f_n = (K d / R) delta + (B / R) d(delta)/dt + (1 / R) d2(delta)/dt2

i.e. MuJoCo's soft contact is a spring-damper (the DEM Eq. 11) *plus an added mass* 1/R that moves
with the constraint. The direct form of ``solref`` (negative numbers) sets ``K = stiffness / d**2``,
``B = damping / d`` (d = dmax, ``solimp[1]``). We use a constant impedance (``solimp = (d, d, ...)``)
and choose::

    solref = (-k_n * c * (1 - d) * A0,  -c_n * c * (1 - d) * A0)

so that ``K d / R = k_n`` [N/m] and ``B / R = c_n`` [N s/m] exactly (c = 1 for the elliptic cone; for
the pyramidal cone the normal force is the sum of four edges whose regulariser MuJoCo rescales,
``c = mu^2 (1 + mu^2) / (2 impratio)``). The static overlap under a load is then F / k_n as in
echinus; the added mass is ``m_add = d / (c (1 - d) A0)``, small for small d. d is chosen from dt
(``MjcfOptions.impedance = None``): friction in MuJoCo has no spring (the tangential rows have K = 0,
``B`` is shared with the normal row, R_t = R / impratio), so sticking is a viscous damper
``impratio * c_n`` with added mass ``impratio * m_add``; explicit in v, it is stable and dead-beat
when ``m_add = dt * c_n``, which fixes d (0.13 at dt = 1 ms, 0.07 at 0.5 ms for the paper's
robot: m_add = 79 g and 39 g, 13 % and 6.5 % of a stance foot's share of the robot). ``impratio``
(default 100) makes sticking strong: creep = F_t / (impratio c_n), 0.4 mm/s under a 3 N tangential
load. Differences that remain: MuJoCo has no tangential spring k_s / c_s (no Cundall-Strack
history: a foot that sticks creeps slowly instead of storing an elastic displacement), its normal
force carries the added mass m_add, and the contact point and normal come from MuJoCo's collision
functions: a heightfield is triangulated (echinus interpolates bilinearly; they agree where a cell is
planar) and a foot within ~3 mm (the overlap cap) of a triangle edge touches two prisms and gets
two contacts, i.e. twice the stiffness. ``friction = (mu_s, ...)``, condim 3 (no torsional or rolling friction).
The foot geoms carry these parameters with ``priority = 1``, so they win over the terrain geoms'.

State conventions
-----------------
qpos = [position (world), quaternion (w, x, y, z) body -> world, q_0 .. q_{N-1}]; qvel = [velocity of
the centre (world), angular velocity (BODY frame: MuJoCo's free joint keeps the rotational velocity
in the local frame; ``tests/test_mujoco.py`` checks it against ``mj_integratePos``), leg rates].
These are exactly echinus' conventions, so ``set_state`` / ``get_state`` copy without conversion.
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Box, Heightfield, Plane, Terrain
from echinus.sim.world import DEFAULT_DT
from echinus.util import validation as v
from echinus.util.quat import matrix_to_quat

MISSING_MESSAGE = "MuJoCo is an optional extra: pip install 'echinus[mujoco]'"


def _mujoco() -> Any:
    """The ``mujoco`` module, or an ImportError that says how to install it."""
    try:
        import mujoco
    except ImportError as e:  # pragma: no cover - exercised only without the extra
        raise ImportError(MISSING_MESSAGE) from e
    return mujoco


@dataclass(frozen=True)
class MjcfOptions:
    """Modelling choices that echinus' kinematic legs and DEM contact leave open (see module doc).

    leg_mass: mass of each leg body [kg], taken out of the base so the robot weighs ``spec.mass``.
    armature: reflected inertia of each slide joint [kg]; None = kv * dt (see module doc: the least
        inertia for which the force-limited servo cannot chatter; 5 kg at dt = 1 ms).
    kv: leg servo gain [N s/m] of the velocity actuators.
    impedance: constant solimp d in (0, 1); None = from dt (dead-beat friction, see module doc).
    impratio: MuJoCo's ratio of normal to frictional regulariser (higher = stiffer sticking).
    cone: "elliptic" or "pyramidal" friction cone.
    limit_impedance: solimp d of the stroke-end joint limits (solref = (2 dt, 1), MuJoCo's stiffest
        safe time constant; higher d = stiffer end stop).
    hub_radius: radius of the visual hub sphere [m].
    """

    leg_mass: float = 1.0e-3
    armature: float | None = None
    kv: float = 3.0e3
    impedance: float | None = None
    impratio: float = 100.0
    cone: str = "elliptic"
    limit_impedance: float = 0.99
    hub_radius: float = 0.05

    def __post_init__(self) -> None:
        v.positive(self.leg_mass, "leg_mass", unit="kg")
        if self.armature is not None:
            v.nonneg(self.armature, "armature", unit="kg")
        v.positive(self.kv, "kv", unit="N s/m")
        if self.impedance is not None:
            v.in_range(self.impedance, "impedance", 0.0, 1.0, lo_open=True, hi_open=True)
        v.in_range(self.impratio, "impratio", 1e-4, None)
        if self.cone not in ("elliptic", "pyramidal"):
            raise v.ConfigError(f"cone = {self.cone!r} is unknown; allowed: elliptic, pyramidal")
        v.in_range(self.limit_impedance, "limit_impedance", 0.0, 1.0, lo_open=True, hi_open=True)
        v.positive(self.hub_radius, "hub_radius", unit="m")


# ------------------------------------------------------------------------------------ geometry
def _f(x: float) -> str:
    return repr(float(x))


def _vec(a: Any) -> str:
    return " ".join(_f(x) for x in np.asarray(a, dtype=np.float64).ravel())


def _z_to(n: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternion of the smallest rotation taking +z to unit vector n."""
    from echinus.util.quat import rotation_between

    return matrix_to_quat(rotation_between(np.array([0.0, 0.0, 1.0]), np.asarray(n, dtype=np.float64)))


def _hfield_xml(name: str, f: Heightfield) -> tuple[str, str]:
    """(asset, geom) XML for an echinus heightfield.

    echinus: ``heights[i, j]`` at (origin_x + i * cell, origin_y + j * cell). MuJoCo: an ``hfield``
    with ``nrow`` x ``ncol`` samples given row-major in ``elevation``, columns along +x, rows along
    -y (the first row given is at +y, image order; measured with ``mj_ray`` on MuJoCo 4.0.1 and
    checked in tests/test_mujoco.py), spanning [-size_x, size_x] x [-size_y, size_y] about the geom,
    elevations normalised to [0, 1] and scaled by ``size_z`` above the geom, a solid base
    ``size_base`` below. Hence ncol = nx, nrow = ny,
    data[r, c] = (heights[c, ny - 1 - r] - h_min) / (h_max - h_min),
    size = ((nx-1) cell / 2, (ny-1) cell / 2, h_max - h_min, base), geom at (centre, h_min).
    """
    h = np.asarray(f.heights, dtype=np.float64)
    nx, ny = h.shape
    lo, hi = float(h.min()), float(h.max())
    span = hi - lo
    z = (h - lo) / span if span > 0 else np.zeros_like(h)
    sz = span if span > 0 else 1e-6
    rx, ry = 0.5 * (nx - 1) * f.cell_size, 0.5 * (ny - 1) * f.cell_size
    base = max(0.05, 0.5 * span)
    asset = (
        f'    <hfield name="{name}" nrow="{ny}" ncol="{nx}" size="{_vec([rx, ry, sz, base])}"\n'
        f'            elevation="{_vec(z.T[::-1])}"/>\n'
    )
    pos = [f.origin[0] + rx, f.origin[1] + ry, lo]
    geom = f'    <geom name="{name}" type="hfield" hfield="{name}" pos="{_vec(pos)}" class="terrain"/>\n'
    return asset, geom


# ------------------------------------------------------------------------------------ MJCF text
def _impedance(spec: RobotSpec, contact: ContactParams, dt: float, opt: MjcfOptions, a0: float) -> float:
    """solimp d: the given one, or the d for which the added mass m_add = dt * c_n (dead-beat
    friction, see module doc), clamped to [0.01, 0.95]."""
    if opt.impedance is not None:
        return float(opt.impedance)
    c = _cone_factor(contact, opt)
    x = dt * contact.c_n * c * a0  # d / (1 - d)
    if not (x > 0.0):
        return 0.5
    return float(min(0.95, max(0.01, x / (1.0 + x))))


def _cone_factor(contact: ContactParams, opt: MjcfOptions) -> float:
    """Normal-direction regulariser of one contact relative to (1 - d) / d * A0 (see module doc)."""
    if opt.cone == "elliptic":
        return 1.0
    mu = max(contact.mu_s, 1e-5)
    return mu * mu * (1.0 + mu * mu) / (2.0 * opt.impratio)


def _xml(
    spec: RobotSpec,
    terrain: Terrain,
    contact: ContactParams,
    dt: float,
    opt: MjcfOptions,
    a0: NDArray[np.float64] | None,
    gravity: Sequence[float] | NDArray[np.float64],
    imp: float = 0.5,
) -> str:
    n = spec.n_legs
    r = spec.foot_radius
    c = _cone_factor(contact, opt)
    foot0 = spec.leg_length_min - r
    lines: list[str] = []
    out = lines.append
    out(f'<mujoco model="echinus-{spec.name}">\n')
    out('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>\n')
    out(
        f'  <option timestep="{_f(dt)}" integrator="implicitfast" cone="{opt.cone}" '
        f'impratio="{_f(opt.impratio)}" gravity="{_vec(gravity)}"/>\n'
    )
    out("  <default>\n")
    out('    <default class="terrain">\n')
    out('      <geom contype="0" conaffinity="1" condim="3" rgba="0.55 0.5 0.45 1"/>\n')
    out("    </default>\n")
    out('    <default class="visual">\n')
    out('      <geom contype="0" conaffinity="0" group="1" rgba="0.3 0.3 0.35 1"/>\n')
    out("    </default>\n")
    out("  </default>\n")
    assets: list[str] = []
    geoms: list[str] = []
    for k, p in enumerate(terrain.primitives):
        if isinstance(p, Plane):
            pos = np.asarray(p.normal) * float(p.offset)
            geoms.append(
                f'    <geom name="plane{k}" type="plane" pos="{_vec(pos)}" quat="{_vec(_z_to(p.normal))}" '
                f'size="0 0 0.1" class="terrain"/>\n'
            )
        elif isinstance(p, Box):
            geoms.append(
                f'    <geom name="box{k}" type="box" pos="{_vec(p.center)}" '
                f'quat="{_vec(matrix_to_quat(p.rotation()))}" size="{_vec(p.half_extents)}" class="terrain"/>\n'
            )
        else:
            a, g = _hfield_xml(f"hfield{k}", p)
            assets.append(a)
            geoms.append(g)
    if assets:
        out("  <asset>\n")
        lines.extend(assets)
        out("  </asset>\n")
    out("  <worldbody>\n")
    out('    <light pos="0 0 3" dir="0 0 -1" directional="true"/>\n')
    lines.extend(geoms)
    base_mass = spec.mass - n * opt.leg_mass
    if base_mass <= 0:
        raise v.ConfigError(
            f"leg_mass = {opt.leg_mass:g} kg times {n} legs is not below the robot mass {spec.mass:g} kg"
        )
    z0 = spec.rest_height()
    out(f'    <body name="base" pos="0 0 {_f(z0)}">\n')
    out('      <freejoint name="root"/>\n')
    out(f'      <inertial pos="0 0 0" mass="{_f(base_mass)}" diaginertia="{_vec(spec.inertia)}"/>\n')
    out(f'      <geom name="hub" type="sphere" size="{_f(opt.hub_radius)}" class="visual"/>\n')
    small_i = opt.leg_mass * (0.4 * r * r)
    armature = opt.armature if opt.armature is not None else opt.kv * dt
    for i in range(n):
        d = spec.leg_directions[i]
        if a0 is not None:
            stiff = contact.k_n * c * (1.0 - imp) * a0[i]
            damp = contact.c_n * c * (1.0 - imp) * a0[i]
        else:
            stiff, damp = 1.0, 1.0
        out(f'      <body name="leg{i}">\n')
        out(
            f'        <joint name="leg{i}" type="slide" axis="{_vec(d)}" range="0 {_f(spec.stroke)}" '
            f'armature="{_f(armature)}" solreflimit="{_f(2.0 * dt)} 1" '
            f'solimplimit="{_f(opt.limit_impedance)} {_f(opt.limit_impedance)} 0.001 0.5 2"/>\n'
        )
        out(
            f'        <inertial pos="{_vec(foot0 * d)}" mass="{_f(opt.leg_mass)}" '
            f'diaginertia="{_vec([small_i] * 3)}"/>\n'
        )
        out(
            f'        <geom name="rod{i}" type="capsule" fromto="{_vec(opt.hub_radius * d)} {_vec((foot0 - r) * d)}" '
            f'size="{_f(0.3 * r)}" class="visual"/>\n'
        )
        out(
            f'        <geom name="foot{i}" type="sphere" size="{_f(r)}" pos="{_vec(foot0 * d)}" contype="1" '
            f'conaffinity="0" condim="3" priority="1" friction="{_f(contact.mu_s)} 0.005 0.0001" '
            f'solref="{_f(-stiff)} {_f(-damp)}" solimp="{_f(imp)} {_f(imp)} 0.001 0.5 2" rgba="0.85 0.35 0.2 1"/>\n'
        )
        out("      </body>\n")
    out("    </body>\n")
    out("  </worldbody>\n")
    out("  <actuator>\n")
    for i in range(n):
        out(
            f'    <velocity name="act{i}" joint="leg{i}" kv="{_f(opt.kv)}" ctrlrange="{_f(-spec.leg_speed)} '
            f'{_f(spec.leg_speed)}" forcerange="{_f(-spec.force_limit)} {_f(spec.force_limit)}"/>\n'
        )
    out("  </actuator>\n")
    out("</mujoco>\n")
    return "".join(lines)


def _check(spec: RobotSpec | None, terrain: Terrain | None, contact: ContactParams | None,
           dt: float) -> tuple[RobotSpec, Terrain, ContactParams, float]:
    spec = spec if spec is not None else RobotSpec.paper12()
    terrain = terrain if terrain is not None else Terrain.flat()
    contact = contact if contact is not None else ContactParams()
    dt = v.in_range(dt, "dt", 0.0, 0.01, lo_open=True, unit="s")
    if len(terrain) == 0:
        raise v.ConfigError("terrain has no primitives")
    return spec, terrain, contact, dt


def mjcf_string(
    spec: RobotSpec | None = None,
    terrain: Terrain | None = None,
    contact: ContactParams | None = None,
    dt: float = DEFAULT_DT,
    options: MjcfOptions | None = None,
    gravity: Sequence[float] | NDArray[np.float64] = (0.0, 0.0, -9.81),
) -> str:
    """The MJCF text of the robot on the terrain (the base placed resting on flat ground).

    Two passes: a first compile gives MuJoCo's inverse-inertia estimates (``body_invweight0``,
    ``dof_invweight0``) that the direct solref mapping needs (module doc), the second writes them in.
    """
    mujoco = _mujoco()
    spec, terrain, contact, dt = _check(spec, terrain, contact, dt)
    opt = options if options is not None else MjcfOptions()
    g = v.vector(gravity, "gravity", 3)
    first = mujoco.MjModel.from_xml_string(_xml(spec, terrain, contact, dt, opt, None, g))
    n = spec.n_legs
    a0 = np.array([first.body_invweight0[first.body(f"leg{i}").id, 0] for i in range(n)])
    # One impedance for all feet (from the mean A0), so every foot has the same added mass.
    d = _impedance(spec, contact, dt, opt, float(np.mean(a0)))
    return _xml(spec, terrain, contact, dt, opt, a0, g, d)








