"""MuJoCo as a plant: ``MujocoWorld``, a drop-in for ``echinus.World`` that steps MuJoCo on the MJCF
model of ``echinus.sim.mjcf`` (whose docstring describes the model and the parameter mapping), state
conversion both ways, and the MJCF export (``echinus export-mjcf``).

MuJoCo is an optional extra (``pip install 'echinus[mujoco]'``), imported only inside the functions here.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Heightfield, Terrain
from echinus.sim.mjcf import MjcfOptions, _check, _mujoco, mjcf_string
from echinus.sim.plant import check_leg_fault, check_reset, check_step, default_position
from echinus.sim.world import DEFAULT_DT, SimulationError, State
from echinus.util import validation as v
from echinus.util.files import atomic_open, staged_dir, write_text

__all__ = ["MujocoWorld", "get_state", "set_state"]


# ------------------------------------------------------------------------------------ state
def set_state(
    model: Any,
    data: Any,
    spec: RobotSpec,
    position: Sequence[float],
    orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
    leg_lengths: Sequence[float] | NDArray[np.float64] | None = None,
    velocity: Sequence[float] = (0.0, 0.0, 0.0),
    angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    leg_rates: Sequence[float] | NDArray[np.float64] | None = None,
) -> None:
    """Write an echinus state into ``data`` (qpos, qvel; then ``mj_forward``).

    position [m] and velocity [m/s] of the centre in the world frame, orientation (w, x, y, z) body ->
    world (MuJoCo's order too), leg_lengths [m] (foot tip from the centre; default all retracted),
    angular_velocity [rad/s] in the BODY frame (= MuJoCo's free-joint qvel[3:6]), leg_rates [m/s].
    """
    mujoco = _mujoco()
    n = spec.n_legs
    # the checks of every plant's reset (sim/plant.py), so that World and MujocoWorld cannot drift apart
    pos, q, legs, vel, om = check_reset(spec, position, orientation, leg_lengths, velocity, angular_velocity)
    lo = spec.leg_length_min
    data.qpos[0:3] = pos
    data.qpos[3:7] = q
    data.qpos[7 : 7 + n] = (np.full(n, lo) if legs is None else legs) - lo
    data.qvel[0:3] = vel
    data.qvel[3:6] = om
    data.qvel[6 : 6 + n] = 0.0 if leg_rates is None else v.vector(leg_rates, "leg_rates", n)
    data.qacc_warmstart[:] = 0.0
    mujoco.mj_forward(model, data)


def get_state(model: Any, data: Any, spec: RobotSpec) -> State:
    """Read ``data`` back in echinus conventions (``echinus.State``); the forces are those of the last
    ``mj_forward``/``mj_step``. contact_forces: (N, 3) total terrain force on each foot, world [N];
    leg_loads: compression along each leg [N] (= -F_i . d_i, as in echinus)."""
    mujoco = _mujoco()
    n = spec.n_legs
    forces = np.zeros((n, 3))
    f6 = np.zeros(6)
    foot_of = _foot_index(model, n)
    for k in range(data.ncon):
        con = data.contact[k]
        g1, g2 = int(con.geom1), int(con.geom2)
        i1, i2 = foot_of.get(g1, -1), foot_of.get(g2, -1)
        if i1 < 0 and i2 < 0:
            continue
        mujoco.mj_contactForce(model, data, k, f6)
        fw = np.asarray(con.frame).reshape(3, 3).T @ f6[:3]  # force on geom2, world frame
        if i2 >= 0:
            forces[i2] += fw
        if i1 >= 0:
            forces[i1] -= fw
    R = np.asarray(data.xmat[model.body("base").id]).reshape(3, 3)
    dirs = spec.leg_directions @ R.T
    loads = -np.einsum("ij,ij->i", forces, dirs)
    return State(
        time=float(data.time),
        position=np.array(data.qpos[0:3]),
        orientation=np.array(data.qpos[3:7]),
        velocity=np.array(data.qvel[0:3]),
        angular_velocity=np.array(data.qvel[3:6]),
        leg_lengths=np.array(data.qpos[7 : 7 + n]) + spec.leg_length_min,
        leg_rates=np.array(data.qvel[6 : 6 + n]),
        contact_forces=forces,
        leg_loads=loads,
    )


_FOOT_CACHE: dict[int, dict[int, int]] = {}


def _foot_index(model: Any, n: int) -> dict[int, int]:
    key = id(model)
    m = _FOOT_CACHE.get(key)
    if m is None or len(m) != n:
        m = {int(model.geom(f"foot{i}").id): i for i in range(n)}
        _FOOT_CACHE[key] = m
    return m


# ------------------------------------------------------------------------------------ the plant
class MujocoWorld:
    """``echinus.World``'s interface on MuJoCo: the same robot, terrain, contact and dt.

    ``step(leg_speeds, n)`` holds the commanded speeds [m/s] (clamped to +-leg_speed) for n steps
    (``mj_step`` with nstep = n); ``state`` is an ``echinus.State``. ``model`` / ``data`` are the
    MuJoCo objects. A simulation that diverges (MuJoCo's bad-qacc warning, or a non-finite state)
    raises ``echinus.SimulationError``.
    """

    def __init__(
        self,
        robot: RobotSpec | None = None,
        terrain: Terrain | None = None,
        contact: ContactParams | None = None,
        dt: float = DEFAULT_DT,
        seed: int = 0,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        options: MjcfOptions | None = None,
    ) -> None:
        mujoco = _mujoco()
        self.robot, self.terrain, self.contact, self.dt = _check(robot, terrain, contact, dt)
        if int(seed) != seed:
            raise v.ConfigError(f"seed = {seed!r} must be an integer")
        self.seed = int(seed)
        self.gravity = v.vector(gravity, "gravity", 3)
        self.options = options if options is not None else MjcfOptions()
        self.xml = mjcf_string(self.robot, self.terrain, self.contact, self.dt, self.options, self.gravity)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._mj = mujoco
        self._bad = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._base = int(self.model.body("base").id)
        self.reset()

    def default_position(self) -> tuple[float, float, float]:
        """Resting on three retracted legs at the origin of flat ground (ignoring the overlap)."""
        return default_position(self.robot)

    def reset(
        self,
        position: Sequence[float] | None = None,
        orientation: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
        leg_lengths: Sequence[float] | NDArray[np.float64] | None = None,
        velocity: Sequence[float] = (0.0, 0.0, 0.0),
        angular_velocity: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Place the robot (as ``World.reset``); time, controls and external wrench restart from zero."""
        self._mj.mj_resetData(self.model, self.data)
        set_state(self.model, self.data, self.robot, self.default_position() if position is None else position,
                  orientation, leg_lengths, velocity, angular_velocity)

    def step(self, leg_speeds: Sequence[float] | NDArray[np.float64], n: int = 1) -> None:
        """Advance n steps of dt holding the commanded leg speeds [m/s]."""
        u, n = check_step(self.robot.n_legs, leg_speeds, n)
        if n == 0:
            return
        s = self.robot.leg_speed
        self.data.ctrl[:] = np.clip(u, -s, s) * self._fault_factor if hasattr(self, "_fault_factor") else np.clip(
            u, -s, s)
        before = int(self.data.warning[self._bad].number)
        self._mj.mj_step(self.model, self.data, int(n))
        if int(self.data.warning[self._bad].number) != before or not np.all(np.isfinite(self.data.qpos)):
            raise SimulationError(
                f"MuJoCo simulation went unstable at t = {self.data.time:.6f} s (bad qacc); reduce dt or k_n"
            )

    @property
    def state(self) -> State:
        return get_state(self.model, self.data, self.robot)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def set_leg_fault(self, leg: int, factor: float, force_limit: float) -> None:
        """A leg fault (echinus.sim.faults): the velocity servo of leg i is commanded factor [0, 1] x the
        command and its force range is +-force_limit [N]. Kept across reset()."""
        i, k, f = check_leg_fault(self.robot, leg, factor, force_limit)
        if not hasattr(self, "_fault_factor"):
            self._fault_factor = np.ones(self.robot.n_legs)
        self._fault_factor[i] = k
        self.model.actuator_forcerange[i] = (-f, f)

    def set_external_wrench(self, force: Sequence[float] = (0, 0, 0), torque: Sequence[float] = (0, 0, 0)) -> None:
        """A force [N] at the centre and a torque [N m], world frame, held until changed."""
        self.data.xfrc_applied[self._base, 0:3] = v.vector(force, "force", 3)
        self.data.xfrc_applied[self._base, 3:6] = v.vector(torque, "torque", 3)

    def apply_impulse(self, impulse: Sequence[float], angular_impulse: Sequence[float] = (0, 0, 0)) -> None:
        """An instantaneous push: linear impulse [N s] at the centre, angular impulse [N m s], world
        frame. The velocity jump is M^-1 J^T (impulse, angular_impulse) over the whole tree."""
        mj = self._mj
        p = v.vector(impulse, "impulse", 3)
        a = v.vector(angular_impulse, "angular_impulse", 3)
        qf = np.zeros(self.model.nv)
        mj.mj_applyFT(self.model, self.data, p, a, np.array(self.data.xipos[self._base]), self._base, qf)
        dq = np.zeros(self.model.nv)
        mj.mj_solveM(self.model, self.data, dq.reshape(1, -1), qf.reshape(1, -1))
        self.data.qvel[:] += dq
        mj.mj_forward(self.model, self.data)

    def energy(self) -> float:
        """Kinetic + gravitational energy [J] (MuJoCo's, without the contact springs)."""
        mj = self._mj
        was = self.model.opt.enableflags
        self.model.opt.enableflags |= int(mj.mjtEnableBit.mjENBL_ENERGY)
        mj.mj_energyPos(self.model, self.data)
        mj.mj_energyVel(self.model, self.data)
        self.model.opt.enableflags = was
        return float(self.data.energy[0] + self.data.energy[1])

    def __repr__(self) -> str:
        return f"MujocoWorld({self.robot!r}, {self.terrain!r}, dt={self.dt:g} s, t={self.time:.3f} s)"


def build_model(
    spec: RobotSpec | None = None,
    terrain: Terrain | None = None,
    contact: ContactParams | None = None,
    dt: float = DEFAULT_DT,
    options: MjcfOptions | None = None,
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
) -> Any:
    """A compiled ``mujoco.MjModel`` of the robot on the terrain."""
    mujoco = _mujoco()
    return mujoco.MjModel.from_xml_string(mjcf_string(spec, terrain, contact, dt, options, gravity))


def contact_mapping(model: Any, foot: int = 0) -> dict[str, float]:
    """What MuJoCo's soft contact of foot ``foot`` amounts to as a DEM law (module doc): normal
    stiffness [N/m], damping [N s/m] and added mass [kg] of the elliptic/pyramidal normal row."""
    g = model.geom(f"foot{foot}")
    solref, solimp = np.asarray(g.solref), np.asarray(g.solimp)
    d = float(solimp[1])
    a0 = float(model.body_invweight0[int(g.bodyid[0]), 0])
    mu = float(g.friction[0])
    if model.opt.cone == 1:  # mjCONE_ELLIPTIC
        c = 1.0
    else:
        c = mu * mu * (1.0 + mu * mu) / (2.0 * float(model.opt.impratio))
    r_n = c * (1.0 - d) / d * a0
    return {
        "impedance": d,
        "A0": a0,
        "k_n": -solref[0] / (d * d) * d / r_n,
        "c_n": -solref[1] / d / r_n,
        "added_mass": 1.0 / r_n,
    }


def write_mjcf(
    path: str | os.PathLike[str],
    spec: RobotSpec | None = None,
    terrain: Terrain | None = None,
    contact: ContactParams | None = None,
    dt: float = DEFAULT_DT,
    options: MjcfOptions | None = None,
) -> None:
    """Write the MJCF file atomically; ``mujoco.MjModel.from_xml_path`` and ``python -m
    mujoco.viewer`` open it."""
    write_text(path, mjcf_string(spec, terrain, contact, dt, options))


def export_mjcf(
    out_path: str | os.PathLike[str],
    robot: RobotSpec | None = None,
    terrain: Terrain | None = None,
    contact: ContactParams | None = None,
    dt: float | None = None,
    *,
    options: MjcfOptions | None = None,
    hfield_files: bool = False,
) -> Path:
    """Write the MJCF model of ``robot`` on ``terrain`` (defaults: the paper robot on flat ground,
    ``ContactParams()``, ``DEFAULT_DT``) to ``out_path`` for ``python -m mujoco.viewer --mjcf=FILE``
    or ``mujoco.MjModel.from_xml_path``; returns the path written.

    Heightfields are written inline (``elevation``) by default, so the file stands alone; with
    ``hfield_files=True`` each goes to ``<stem>.hfield<k>.bin`` beside it (MuJoCo's binary
    heightfield format: int32 nrow, int32 ncol, float32 data), referenced by a relative ``file=``
    that MuJoCo resolves against the model's folder, so the pair can be moved together. Every file
    is written atomically, and the result is loaded back with ``MjModel.from_xml_path`` (the
    viewer's own loader) and checked against the in-memory model before returning.
    """
    mujoco = _mujoco()
    spec, terrain, contact, dt = _check(robot, terrain, contact, DEFAULT_DT if dt is None else dt)
    path = Path(out_path)
    if path.suffix.lower() == ".mjb":
        raise v.ConfigError(f"{path}: export writes MJCF (XML); use a .xml name")
    if path.is_dir():
        raise v.ConfigError(f"--out {path}: is a folder; give the MJCF file to write, e.g. {path / 'echinus.xml'}")
    # The XML and its heightfield files are made in a staging folder beside the target (inside the
    # same folder, so one filesystem), checked by loading them back, and only then moved in together.
    with staged_dir(path.parent) as stage:
        _export_into(stage, path.name, spec, terrain, contact, dt, options, hfield_files, mujoco)
    return path


def _export_into(folder: Path, file_name: str, spec: RobotSpec, terrain: Terrain, contact: ContactParams, dt: float,
                 options: MjcfOptions | None, hfield_files: bool, mujoco: Any) -> None:
    import re

    path = folder / file_name
    text = mjcf_string(spec, terrain, contact, dt, options)
    if hfield_files:
        for k, p in enumerate(terrain.primitives):
            if not isinstance(p, Heightfield):
                continue
            h = np.asarray(p.heights, dtype=np.float64)
            lo, span = float(h.min()), float(np.ptp(h))
            # MuJoCo stores an inline ``elevation`` with its rows reversed (image order, first row at
            # +y) but a binary file's rows as given: the file holds what MuJoCo stores, row r at
            # y = -size_y + r cell, i.e. heights.T normalised (_hfield_xml writes heights.T[::-1]).
            z = ((h - lo) / span if span > 0 else np.zeros_like(h)).T
            name = f"{path.stem}.hfield{k}.bin"
            blob = np.array(z.shape, dtype="<i4").tobytes() + np.ascontiguousarray(z, dtype="<f4").tobytes()
            with atomic_open(path.parent / name, "wb") as f:
                f.write(blob)
            text, hits = re.subn(rf'(<hfield name="hfield{k}"[^>]*?)\s+elevation="[^"]*"', rf'\1 file="{name}"', text)
            if hits != 1:  # pragma: no cover - guards the pattern against changes of _hfield_xml
                raise RuntimeError(f"hfield{k}: elevation attribute not found in the MJCF text")
    write_text(path, text)
    m = mujoco.MjModel.from_xml_path(str(path.resolve()))
    ref = mujoco.MjModel.from_xml_string(mjcf_string(spec, terrain, contact, dt, options))
    if (m.nq, m.nv, m.nu, m.ngeom, m.nhfield) != (ref.nq, ref.nv, ref.nu, ref.ngeom, ref.nhfield) or not np.allclose(
            m.hfield_data, ref.hfield_data, atol=1e-6):  # pragma: no cover - a broken export
        raise RuntimeError(f"{path}: the written model does not match the one echinus builds")
