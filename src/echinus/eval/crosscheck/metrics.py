"""The cross-check's runs and metrics (docs/cross-check.md): the plant for each engine, start poses,
gait traces, tips and stance forces, and the study configuration.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import core_gait_params
from echinus.control.gait import GaitParams
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.plants import make_plant
from echinus.sim.world import DEFAULT_DT
from echinus.util.quat import quat_to_matrix

TICK = 0.01  # [s] control tick of the gait law (the IMU rate, 100 Hz)


TIP_HOLD = 0.2  # [s] a new standing face must last this long to count as a tip


STANCE_FORCE = 0.5  # [N] a foot with a larger normal force is a stance foot


G = 9.81


# ------------------------------------------------------------------------------------ plants
def _mujoco_plant(spec: RobotSpec, terrain: Terrain | None, contact: ContactParams, dt: float,
                  options: Any = None) -> Any:
    from echinus.sim.mjcf import MjcfOptions
    from echinus.sim.mujoco_world import MujocoWorld

    return MujocoWorld(spec, terrain, contact, dt, 0, options=options if options is not None else MjcfOptions())


def plant_for(engine: str, spec: RobotSpec, contact: ContactParams, dt: float, terrain: Terrain | None = None,
              options: Any = None) -> Any:
    """``echinus`` (the nominal plant) or ``mujoco`` (with ``options``: an ``MjcfOptions``)."""
    if engine == "echinus":
        return make_plant("nominal", spec, terrain, contact, dt, 0)
    if engine == "mujoco":
        if options is None:
            return make_plant("mujoco", spec, terrain, contact, dt, 0)
        return _mujoco_plant(spec, terrain, contact, dt, options)
    raise ValueError(f"engine = {engine!r} is unknown; allowed: echinus, mujoco")


def start_pose(spec: RobotSpec, attitude: str) -> dict[str, Any]:
    """reset() kwargs of a start attitude (``ATTITUDES``): at the origin, lowest foot on the ground."""
    axis, deg = ATTITUDES[attitude]
    h = 0.5 * math.radians(deg)
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    q = np.array([math.cos(h), *(math.sin(h) * a)])
    return {"position": (0.0, 0.0, spec.rest_height(quat_to_matrix(q))), "orientation": tuple(q)}


# ------------------------------------------------------------------------------------ traces
def gait_trace(plant: Any, heading: float, duration: float, start: dict[str, Any] | None = None,
               gait: GaitParams | None = None) -> dict[str, NDArray[np.float64]]:
    """The gait law closed around ``plant`` at a fixed ``heading`` [rad] for ``duration`` [s] from
    ``start`` (reset kwargs). One ``run_gait`` call per 10 ms tick (``steps_per_tick = round(0.01 /
    dt)``), with the state read after each: time, position, orientation, normal and tangential force
    per foot (flat ground: world z and horizontal parts of ``contact_forces``), leg lengths, commands."""
    spec = plant.robot
    plant.reset(**(start or {}))
    params = core_gait_params(gait if gait is not None else GaitParams(), spec)
    gstate = _core.GaitState()
    spt = int(round(TICK / plant.dt))
    ticks = int(round(duration / TICK))
    n = spec.n_legs
    rec = {"time": np.empty(ticks + 1), "position": np.empty((ticks + 1, 3)), "orientation": np.empty((ticks + 1, 4)),
           "fn": np.empty((ticks + 1, n)), "ft": np.empty((ticks + 1, n)), "leg_lengths": np.empty((ticks + 1, n)),
           "commands": np.zeros((ticks + 1, n))}

    def put(k: int, s: Any) -> None:
        rec["time"][k], rec["position"][k], rec["orientation"][k] = s.time, s.position, s.orientation
        f = np.asarray(s.contact_forces)
        rec["fn"][k], rec["ft"][k] = f[:, 2], np.hypot(f[:, 0], f[:, 1])
        rec["leg_lengths"][k] = s.leg_lengths

    put(0, plant.state)
    run = plant.run_gait
    for k in range(1, ticks + 1):
        out = run(gstate, params, float(heading), spt, 1, None)
        rec["commands"][k] = np.asarray(out["commands"])[0]
        put(k, plant.state)
    return rec


def standing_faces(spec: RobotSpec, orientation: NDArray[np.float64]) -> list[tuple[int, ...]]:
    """Per sample, the three legs that point most steeply down (the face the robot stands on)."""
    out = []
    for q in orientation:
        down = -(spec.leg_directions @ quat_to_matrix(q).T)[:, 2]
        out.append(tuple(sorted(int(i) for i in np.argsort(-down)[:3])))
    return out


def tip_times(spec: RobotSpec, rec: dict[str, NDArray[np.float64]], hold: float = TIP_HOLD) -> NDArray[np.float64]:
    """Times [s] of the tips: the standing face changes and the new one lasts ``hold`` [s]."""
    faces = standing_faces(spec, rec["orientation"])
    t = rec["time"]
    dt = float(t[1] - t[0]) if len(t) > 1 else TICK
    need = max(1, int(round(hold / dt)))
    cur, cand, since = faces[0], None, 0
    ev: list[float] = []
    for k, f in enumerate(faces):
        if f == cur:
            cand = None
            continue
        if f != cand:
            cand, since = f, k
        if k - since + 1 >= need:
            ev.append(round(float(t[since]), 6))
            cur, cand = f, None
    return np.asarray(ev)


def _wrap_deg(a: float) -> float:
    return float((a + 180.0) % 360.0 - 180.0)


def run_metrics(spec: RobotSpec, rec: dict[str, NDArray[np.float64]], heading: float) -> dict[str, float]:
    """Rolled distance per second, heading drift, cycle period, stance forces of one gait trace."""
    t, p = rec["time"], rec["position"]
    T = float(t[-1] - t[0])
    d = p[-1, :2] - p[0, :2]
    e = np.array([math.cos(heading), math.sin(heading)])
    nrm = np.array([-e[1], e[0]])
    tips = tip_times(spec, rec)
    iv = np.diff(tips)
    fn, ft = rec["fn"][1:], rec["ft"][1:]
    st = fn > STANCE_FORCE
    n_st = st.sum(axis=1)
    per_leg = fn.sum(axis=1)[n_st > 0] / n_st[n_st > 0]
    dist = float(d @ e)
    return {
        "duration_s": T,
        "distance_m": dist,
        "rate_m_per_s": dist / T,
        "speed_m_per_s": float(np.linalg.norm(d)) / T,
        "lateral_m": float(d @ nrm),
        "drift_deg": _wrap_deg(math.degrees(math.atan2(d[1], d[0]) - heading)) if np.linalg.norm(d) > 1e-3 else
        float("nan"),
        "tips": int(len(tips)),
        "first_tip_s": float(tips[0] - t[0]) if len(tips) else float("nan"),
        "period_mean_s": float(np.mean(iv)) if len(iv) else float("nan"),  # the cycle period
        "period_s": float(np.median(iv)) if len(iv) else float("nan"),  # median interval: the fast cycle
        "distance_per_tip_m": dist / len(tips) if len(tips) else float("nan"),
        "stance_legs": float(np.mean(n_st)),
        "force_per_stance_leg_N": float(np.mean(per_leg)) if per_leg.size else float("nan"),
        "force_peak_N": float(fn.max()),
        "force_p99_N": float(np.percentile(fn[st], 99)) if st.any() else float("nan"),
        "friction_use": float(np.mean(ft[st] / fn[st])) if st.any() else float("nan"),
        "weight_check": float(np.mean(fn.sum(axis=1)) / (spec.mass * G)),
    }


#: Start attitudes: name -> (rotation axis, angle [deg]) applied to the resting face-down pose.
#: The tilted ones are released on their lowest foot and rock back onto a face while the gait runs.
ATTITUDES: dict[str, tuple[tuple[float, float, float], float]] = {
    "face": ((1.0, 0.0, 0.0), 0.0),
    "tilt-x10": ((1.0, 0.0, 0.0), 10.0),
    "tilt-y10": ((0.0, 1.0, 0.0), 10.0),
}


# ------------------------------------------------------------------------------------ study (a)
@dataclass
class Config:
    """What the study runs (``quick`` shrinks every part to a CI-sized smoke run)."""

    headings_deg: Sequence[float] = (0.0, 7.5, 15.0, 22.5, 30.0, 37.5, 45.0, 52.5)
    attitudes: Sequence[str] = ("face", "tilt-x10", "tilt-y10")
    duration: float = 40.0
    sweep_headings_deg: Sequence[float] = (0.0, 7.5, 15.0, 22.5, 30.0, 37.5, 45.0, 52.5)
    sweep_duration: float = 30.0
    replay_timeout: float = 120.0
    prototype_seeds: Sequence[int] = (0, 1, 2, 3)
    dt: float = DEFAULT_DT
    spec: RobotSpec = field(default_factory=RobotSpec.paper12)
    contact: ContactParams = field(default_factory=ContactParams)

    @classmethod
    def quick(cls) -> Config:
        return cls(headings_deg=(0.0, 30.0), attitudes=("face",), duration=8.0, sweep_headings_deg=(30.0,),
                   sweep_duration=8.0, replay_timeout=40.0, prototype_seeds=(0,))


METRICS = ("rate_m_per_s", "drift_deg", "period_mean_s", "period_s", "first_tip_s", "force_per_stance_leg_N",
           "force_peak_N", "force_p99_N", "stance_legs", "friction_use")
