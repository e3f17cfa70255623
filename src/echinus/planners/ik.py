"""The inverse-kinematics rolling gait of Nozaki et al. (2018) (docs/baselines.md): the base moves along
the path at a set height and each stance leg's length is solved so that its foot stays put.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.gaitfile import GaitFile
from echinus.control.routes import Route
from echinus.model.robot import RobotSpec
from echinus.planners.common import _axis_angle, _path_meta, _rate_limited_commands
from echinus.util import validation as v


# ============================================================================= inverse-kinematics gait
@dataclass
class IkPlan:
    """The IK planner's result: the gait file and its kinematic model per tick."""

    gait: GaitFile
    centre: NDArray[np.float64]  # (K, 3) planned centre at the end of each tick
    rotation: NDArray[np.float64]  # (K, 3, 3) planned body -> world rotation
    stance: NDArray[np.bool_]  # (K, N) leg i is a stance leg (foot fixed) during tick k
    foot_points: NDArray[np.float64]  # (K, N, 3) fixed foot-centre points of stance legs (nan otherwise)
    ik_lengths: NDArray[np.float64]  # (K, N) the IK solution before rate limiting (nan off stance)
    phase: NDArray[np.int8]  # (K,) 0 = stand up, 1 = rolling, 2 = final retraction
    reached: bool
    params: dict[str, Any] = field(default_factory=dict)

    def foot_errors(self) -> NDArray[np.float64]:
        """(K, N) distance [m] between each stance foot's centre (from the gait's leg lengths) and the
        point where it touched down; nan off stance."""
        spec = self.gait.robot
        w = np.einsum("kij,nj->kni", self.rotation, spec.leg_directions)
        foot = self.centre[:, None, :] + w * (self.gait.leg_lengths - spec.foot_radius)[..., None]
        err = np.linalg.norm(foot - self.foot_points, axis=2)
        return np.where(self.stance, err, np.nan)

    def foot_heights(self) -> NDArray[np.float64]:
        """(K, N) height [m] of each stance foot's lowest point above the ground (0 = touching); nan
        off stance."""
        spec = self.gait.robot
        w = np.einsum("kij,nj->kni", self.rotation, spec.leg_directions)
        z = self.centre[:, None, 2] + w[..., 2] * (self.gait.leg_lengths - spec.foot_radius) - spec.foot_radius
        return np.where(self.stance, z, np.nan)


def ik_plan(
    spec: RobotSpec,
    path: Route,
    tick_period: float = 0.01,
    *,
    height: float = 0.24,
    speed: float = 0.02,
    stand_time: float | None = None,
    final_retract: bool = True,
    ik_mode: str = "ground",
) -> IkPlan:
    """Plan the inverse-kinematics rolling gait (after Nozaki et al. 2018) kinematically.

    After standing up on its three stance legs, the base centre moves along the path at ``height`` [m]
    and ``speed`` [m/s] and the body rolls like a ball on the foot-centre plane: omega = v / h_f
    (h_f = height - foot radius) about the horizontal axis perpendicular to the motion. Each stance
    leg's length puts its foot on the ground along its direction (``ik_mode="ground"``) or at the
    projection of its touchdown point (``"fixed"``). A leg touches down ahead when that solution enters
    the stroke; it was extended in the air beforehand at leg speed. It lifts off and retracts when the
    solution leaves the stroke. Every other leg retracts. Radial legs cannot keep three feet exactly
    fixed (docs/baselines.md), so the foot drifts in the model at -v tan^2(theta) off its touchdown point:
    under 1 mm near the vertical, centimetres over a whole stance.

    Args:
        height: set height of the centre [m], in [leg_length_min, leg_length_max).
        speed: base speed along the path [m/s], <= leg_speed (so the stance leg never saturates).
        stand_time: duration of the stand-up phase [s] (default: what the leg speed needs).
        final_retract: retract every leg at the end (the robot settles on its retracted hull).
        ik_mode: ``"ground"`` (default) or ``"fixed"`` (see above).
    """
    tick = v.positive(tick_period, "tick_period", unit="s")
    if ik_mode not in ("ground", "fixed"):
        raise v.ConfigError(f"ik_mode = {ik_mode!r} is unknown; allowed: ground, fixed")
    rf, lmin, lmax, vmax = spec.foot_radius, spec.leg_length_min, spec.leg_length_max, spec.leg_speed
    h = v.in_range(height, "height", lmin, lmax, hi_open=True, unit="m")
    vb = v.in_range(speed, "speed", 0.0, vmax, lo_open=True, unit="m/s")
    n = spec.n_legs
    d = spec.leg_directions
    hf = h - rf  # height of the foot-centre plane below the centre
    c = np.array([*path.start, spec.rest_height()], dtype=np.float64)
    r = np.eye(3)
    cen: list[NDArray[np.float64]] = []
    rots: list[NDArray[np.float64]] = []
    stance_rows: list[NDArray[np.bool_]] = []
    foot_rows: list[NDArray[np.float64]] = []
    ik_rows: list[NDArray[np.float64]] = []
    phases: list[int] = []
    # ---- stand up: the three stance legs extend, the centre rises vertically (feet slide inward in
    # this phase; it is not part of the no-slip rolling plan).
    w = d @ r.T
    face = np.argsort(w[:, 2])[:3]
    z0 = c[2]
    wz = -w[face, 2]
    t_need = (h - z0) / float(np.min(wz)) / vmax
    t_up = max(t_need, float(stand_time) if stand_time is not None else t_need * 1.25)
    n_up = max(1, int(math.ceil(t_up / tick)))
    for k in range(1, n_up + 1):
        zc = z0 + (h - z0) * k / n_up
        row = np.full(n, lmin)
        row[face] = np.maximum(lmin, rf + (zc - rf) / wz)
        c2 = c.copy()
        c2[2] = zc
        cen.append(c2)
        rots.append(r.copy())
        stance_rows.append(np.zeros(n, bool))
        foot_rows.append(np.full((n, 3), np.nan))
        ik_rows.append(row)
        phases.append(0)
    c[2] = h
    # ---- rolling: the centre moves along the path at height h and speed v; the body rolls like a
    # ball whose contact plane is the foot-centre plane: omega = v / h_f about z x t.
    s = 0.0
    n_roll = int(math.ceil(path.length / (vb * tick)))
    omega = vb / hf
    feet_fixed = np.full((n, 3), np.nan)  # touchdown points of the current stance legs
    in_stance = np.zeros(n, bool)
    touchdowns = 0
    liftoffs = 0
    c_prev = c.copy()
    t_hat = np.array([*path.tangent_at(0.0), 0.0])
    w = d @ r.T
    for i in face:  # the three legs it stood up on are the first stance legs
        in_stance[i] = True
        feet_fixed[i] = c + w[i] * (hf / -w[i, 2])
    st_prev = in_stance.copy()
    for k in range(1, n_roll + 1):
        s = min(path.length, k * vb * tick)
        xy = path.point_at(s)
        c = np.array([xy[0], xy[1], h])
        step = c - c_prev
        dist = float(np.linalg.norm(step[:2]))
        if dist > 0:
            t_hat = np.array([step[0], step[1], 0.0]) / dist
            r = _axis_angle(np.cross(np.array([0.0, 0.0, 1.0]), t_hat), omega * dist / vb) @ r
        c_prev = c
        w = d @ r.T
        down = w[:, 2] < -1e-9
        l_ray = np.where(down, rf + hf / np.where(down, -w[:, 2], 1.0), np.inf)  # foot on the ground
        row = np.full(n, lmin)
        fr = np.full((n, 3), np.nan)
        for i in range(n):
            if in_stance[i]:
                # Stance: the length that keeps the foot at its touchdown point (along the leg).
                li = float(l_ray[i]) if ik_mode == "ground" else rf + float((feet_fixed[i] - c) @ w[i])
                if not (lmin <= li <= lmax) or not down[i]:
                    in_stance[i] = False  # the solution left the stroke: lift off, retract
                    liftoffs += 1
                else:
                    row[i] = li
                    fr[i] = feet_fixed[i]
                    continue
            if down[i] and lmin <= l_ray[i] <= lmax and float(w[i, :2] @ t_hat[:2]) >= 0 and not st_prev[i]:
                # Touch down ahead: the leg (extended beforehand) reaches the ground here.
                in_stance[i] = True
                feet_fixed[i] = c + w[i] * (l_ray[i] - rf)
                row[i] = l_ray[i]
                fr[i] = feet_fixed[i]
                touchdowns += 1
        st_prev = in_stance.copy()
        cen.append(c.copy())
        rots.append(r.copy())
        stance_rows.append(in_stance.copy())
        foot_rows.append(fr)
        ik_rows.append(row)
        phases.append(1)
    # ---- final retraction (the robot settles on its hull; not part of the plan's kinematics)
    n_fin = int(math.ceil((lmax - lmin) / (vmax * tick))) + 1 if final_retract else 0
    for _k in range(n_fin):
        cen.append(c.copy())
        rots.append(r.copy())
        stance_rows.append(np.zeros(n, bool))
        foot_rows.append(np.full((n, 3), np.nan))
        ik_rows.append(np.full(n, lmin))
        phases.append(2)
    planned = np.array(ik_rows)
    stance = np.array(stance_rows)
    # The leg that touches down next extends in the air beforehand: backward pass at leg speed.
    pre = planned.copy()
    for k in range(len(pre) - 2, -1, -1):
        pre[k] = np.maximum(pre[k], pre[k + 1] - vmax * tick)
    phase_arr = np.array(phases, dtype=np.int8)
    # Stance and stand-up lengths are exact requirements; the pre-extension must not lift them.
    fixed = stance | ((phase_arr == 0)[:, None] & (planned > lmin))
    pre[fixed] = planned[fixed]
    cmds, actual, clipped = _rate_limited_commands(spec, pre, tick, np.full(n, lmin))
    ik_len = np.where(stance, planned, np.nan)
    clipped_stance = int(np.count_nonzero(stance & (np.abs(actual - planned) > 1e-9)))
    params = {"height_m": h, "speed_mps": vb, "stand_time_s": n_up * tick, "final_retract": final_retract,
              "ik_mode": ik_mode,
              "nominal_roll_rate_radps": vb / hf}
    reached = True
    w_all = np.einsum("kij,nj->kni", np.array(rots), d)
    feet_z = np.array(cen)[:, None, 2] + w_all[..., 2] * (actual - rf)
    swing = ~stance & (phase_arr == 1)[:, None]
    clearance = float(np.min(np.where(swing, feet_z - rf, np.inf))) if swing.any() else math.inf
    meta = {"method": "ik", "reference": "Nozaki et al. 2018", "path": _path_meta(path), "plan": params,
            "plan_summary": {"ticks": int(len(planned)), "touchdowns": touchdowns, "liftoffs": liftoffs,
                             "clipped_commands": clipped, "clipped_stance_ticks": clipped_stance,
                             "min_swing_foot_clearance_m": clearance,
                             "planned_end": np.asarray(cen[-1]).tolist()}}
    init = {"position": [float(path.start[0]), float(path.start[1]), spec.rest_height()],
            "orientation": [1.0, 0.0, 0.0, 0.0], "leg_lengths": [lmin] * n}
    g = GaitFile(spec, tick, cmds, actual, init, meta)
    return IkPlan(g, np.array(cen), np.array(rots), stance, np.array(foot_rows), ik_len, phase_arr,
                  reached, params)


def ik_gait(spec: RobotSpec, path: Route, tick_period: float = 0.01, **kw: Any) -> GaitFile:
    """The inverse-kinematics gait as a gait file (see ``ik_plan`` for the parameters)."""
    return ik_plan(spec, path, tick_period, **kw).gait
