"""The manual discrete gait of Wagenknecht & Apostolopoulos (2010), planned on the support triangle
(docs/baselines.md): tip over the edge the heading picks, settle, repeat.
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
from echinus.planners.common import (
    _feet,
    _path_meta,
    _rate_limited_commands,
    _roll_about,
    _stance_face,
    _unit2,
    signed_offsets,
)
from echinus.util import validation as v


# ============================================================================= discrete gait
@dataclass
class DiscreteStep:
    """One face-to-face step of the discrete planner (its kinematic model)."""

    face: tuple[int, int, int]  # stance legs before the step
    edge: tuple[int, int]  # the edge tipped over
    pusher: int  # the stance leg opposite the edge, extended
    new_leg: int  # the leg that lands (new face = edge + new_leg)
    direction: NDArray[np.float64]  # outward edge normal in the ground plane (unit)
    desired: NDArray[np.float64]  # desired direction (unit) toward the lookahead point
    extension: float  # [m] leg extension needed to bring the centre past the edge (+ margin)
    tip_angle: float  # [rad] body rotation about the edge when the centre passes it
    roll_angle: float  # [rad] total rotation about the edge, face to face
    start: NDArray[np.float64]  # centre at rest before the step (x, y, z)
    end: NDArray[np.float64]  # centre at rest after the step
    ticks: tuple[int, int, int, int]  # extend, tip hold, retract, settle


@dataclass
class DiscretePlan:
    """The discrete planner's result: its steps, the gait file, and per-tick plan quantities."""

    gait: GaitFile
    steps: list[DiscreteStep]
    rest_positions: NDArray[np.float64]  # (S+1, 3) planned centre at rest before/after each step
    reached: bool
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def step_lengths(self) -> NDArray[np.float64]:
        return np.linalg.norm(np.diff(self.rest_positions[:, :2], axis=0), axis=1)


def discrete_plan(
    spec: RobotSpec,
    path: Route,
    tick_period: float = 0.01,
    *,
    tip_margin: float = 0.01,
    tip_time: float = 1.0,
    settle_time: float = 0.5,
    lookahead: float | None = None,
    goal_tolerance: float | None = None,
    tie_tolerance: float = 0.02,
    max_steps: int = 400,
) -> DiscretePlan:
    """Plan the manual discrete gait (Wagenknecht & Apostolopoulos 2010) kinematically.

    Args:
        spec: the robot (any leg layout whose retracted tips have triangular hull faces).
        path: the desired path; the robot starts at rest at its start in the reset pose.
        tick_period: control period of the gait file [s] (0.01 s = the proposed method's 100 Hz).
        tip_margin: how far [m] past the edge (horizontally) the planner puts the centre of mass
            before it stops extending.
        tip_time: hold after the extension, for the fall onto the next face [s].
        settle_time: hold after the retraction [s].
        lookahead: distance along the path of the point the heading aims at [m] (default: the
            robot radius, as the tracker).
        goal_tolerance: the plan ends when the centre is this close to the path's end with the path
            covered [m] (default: one face-to-face step on retracted legs).
        tie_tolerance: two edges whose alignment with the desired direction (cosine) differs by less
            than this are a tie, broken toward the side of the path opposite the last excursion.
        max_steps: upper bound on the number of steps.
    """
    tick = v.positive(tick_period, "tick_period", unit="s")
    v.nonneg(tip_margin, "tip_margin", unit="m")
    v.nonneg(tip_time, "tip_time", unit="s")
    v.nonneg(settle_time, "settle_time", unit="s")
    rf, lmin, lmax, vmax = spec.foot_radius, spec.leg_length_min, spec.leg_length_max, spec.leg_speed
    la = spec.radius if lookahead is None else v.positive(lookahead, "lookahead", unit="m")
    n = spec.n_legs
    c = np.array([*path.start, spec.rest_height()], dtype=np.float64)
    c[2] = spec.rest_height()
    r = np.eye(3)
    lengths = np.full(n, lmin)
    steps: list[DiscreteStep] = []
    rests = [c.copy()]
    rows: list[NDArray[np.float64]] = []  # planned leg lengths per tick
    s_prog = 0.0
    reached = False
    tol = goal_tolerance
    if tol is None:
        tol = _nominal_step(spec)
    last_side = 0.0  # side of the path (signed offset) of the last rest position off the path
    stalled = 0
    best_goal = math.inf
    for _ in range(int(max_steps)):
        s_prog = max(s_prog, path.closest(c[:2], s_prog, s_prog + max(4 * spec.radius, 0.5))[0])
        d_goal = float(np.linalg.norm(c[:2] - path.end))
        if path.length - s_prog <= tol and d_goal <= tol + 1e-9:
            reached = True
            break
        if path.length - s_prog <= tol:  # path covered but the end not within tol: stop when stuck
            stalled = stalled + 1 if d_goal >= best_goal - 1e-9 else 0
            best_goal = min(best_goal, d_goal)
            if stalled >= 3:
                break
        off = float(signed_offsets(path, c[:2])[0])
        if abs(off) > 0.25 * tol:
            last_side = math.copysign(1.0, off)
        target = path.point_at(min(path.length, s_prog + la))
        if s_prog + la >= path.length:
            target = path.end
        desired = _unit2(np.asarray(target) - c[:2])
        face = _stance_face(spec, c, r, lengths)
        feet = _feet(spec, c, r, lengths)
        # Outward horizontal normals of the three edges of the support triangle.
        cands = []
        for opp in face:
            e = tuple(i for i in face if i != opp)
            pb, pc = feet[e[0]], feet[e[1]]
            ax = pc - pb
            ax[2] = 0.0
            ax /= np.linalg.norm(ax)
            nrm = np.array([-ax[1], ax[0]])
            if np.dot(nrm, feet[opp, :2] - pb[:2]) > 0:
                nrm = -nrm
            cands.append((float(np.dot(nrm, desired)), opp, e, nrm))
        cands.sort(key=lambda x: -x[0])
        best = cands[0]
        if cands[1][0] > best[0] - tie_tolerance:
            # Two edges equally good (the heading bisects them): go to the side of the path opposite
            # to the last excursion, so that the zigzag straddles the path.
            tan = path.tangent_at(s_prog)
            lat = [float(tan[0] * x[3][1] - tan[1] * x[3][0]) for x in cands[:2]]
            pick = 0 if (lat[0] * last_side <= lat[1] * last_side) else 1
            best = cands[pick]
        _, pusher, edge, nrm = best
        pb = feet[edge[0]].copy()
        axis = np.cross(np.array([0.0, 0.0, 1.0]), np.array([nrm[0], nrm[1], 0.0]))  # tips toward nrm

        def required_length(phi: float, c: NDArray[np.float64] = c, r: NDArray[np.float64] = r,
                pusher: int = pusher, pb: NDArray[np.float64] = pb,
                            axis: NDArray[np.float64] = axis, nrm: NDArray[np.float64] = nrm) -> float:
            c2, r2 = _roll_about(c, r, pb, axis, nrm, phi, rf)
            wz = float((r2 @ spec.leg_directions[pusher])[2])
            return rf + (rf - c2[2]) / wz if wz < -1e-9 else math.inf

        def past_edge(phi: float, c: NDArray[np.float64] = c, r: NDArray[np.float64] = r,
                pb: NDArray[np.float64] = pb, axis: NDArray[np.float64] = axis,
                      nrm: NDArray[np.float64] = nrm) -> float:
            c2, _ = _roll_about(c, r, pb, axis, nrm, phi, rf)
            pivot = pb[:2] + rf * phi * nrm
            return float(np.dot(c2[:2] - pivot, nrm))

        # Tip angle: the centre of mass tip_margin past the edge line (bisection; monotone in phi).
        lo_a, hi_a = 0.0, math.pi / 2
        for _it in range(80):
            mid = 0.5 * (lo_a + hi_a)
            if past_edge(mid) >= tip_margin:
                hi_a = mid
            else:
                lo_a = mid
        phi_tip = hi_a
        l_tip = required_length(phi_tip)
        if not (l_tip <= lmax + 1e-12):
            raise v.ConfigError(f"discrete gait: leg {pusher} would need {l_tip:.4f} m to tip over edge {edge}; "
                                f"the stroke ends at {lmax:g} m (lower tip_margin)")
        ext = l_tip - lengths[pusher]
        # Fall onto the neighbouring face: the first other foot to reach the ground.
        lengths_tip = lengths.copy()
        lengths_tip[pusher] = l_tip
        others = [i for i in range(n) if i not in edge]

        def lowest(phi: float, c: NDArray[np.float64] = c, r: NDArray[np.float64] = r,
                lengths_tip: NDArray[np.float64] = lengths_tip, others: list[int] = others,
                   pb: NDArray[np.float64] = pb, axis: NDArray[np.float64] = axis,
                   nrm: NDArray[np.float64] = nrm) -> tuple[float, int]:
            c2, r2 = _roll_about(c, r, pb, axis, nrm, phi, rf)
            z = _feet(spec, c2, r2, lengths_tip)[others, 2] - rf
            k = int(np.argmin(z))
            return float(z[k]), others[k]

        phi = phi_tip
        dphi = math.radians(0.25)
        while lowest(phi + dphi)[0] > 0 and phi < math.pi:
            phi += dphi
        a_lo, a_hi = phi, phi + dphi
        for _it in range(80):
            mid = 0.5 * (a_lo + a_hi)
            if lowest(mid)[0] > 0:
                a_lo = mid
            else:
                a_hi = mid
        phi_land = a_hi
        new_leg = lowest(phi_land)[1]
        c_new, r_new = _roll_about(c, r, pb, axis, nrm, phi_land, rf)
        # Timing from the kinematics: extension / leg speed, tip hold, retraction, settle.
        n_ext = max(1, int(math.ceil(ext / (vmax * tick) - 1e-9)))
        n_tip = int(round(tip_time / tick))
        n_ret = n_ext
        n_set = int(round(settle_time / tick))
        base = lengths.copy()
        ramp = np.minimum(base[pusher] + vmax * tick * np.arange(1, n_ext + 1), l_tip)
        for k in range(n_ext):
            row = base.copy()
            row[pusher] = ramp[k]
            rows.append(row)
        held = base.copy()
        held[pusher] = l_tip
        rows += [held.copy() for _k in range(n_tip)]
        down = np.maximum(l_tip - vmax * tick * np.arange(1, n_ret + 1), lmin)
        for k in range(n_ret):
            row = base.copy()
            row[pusher] = down[k]
            rows.append(row)
        rows += [base.copy() for _k in range(n_set)]
        # The new rest state: on the landed face with every leg retracted (rigid, no slip).
        c, r = c_new, r_new
        c[2] = spec.rest_height(r)
        steps.append(DiscreteStep(face=face, edge=edge, pusher=pusher, new_leg=new_leg,  # type: ignore[arg-type]
                                  direction=np.asarray(nrm), desired=desired, extension=float(ext),
                                  tip_angle=float(phi_tip), roll_angle=float(phi_land), start=rests[-1].copy(),
                                  end=c.copy(), ticks=(n_ext, n_tip, n_ret, n_set)))
        rests.append(c.copy())
    planned = np.array(rows) if rows else np.zeros((0, n))
    # Legs not being moved are commanded to retract (-v), as the discrete gait keeps them pinned at the
    # stop; the planned length is L_min either way.
    cmds, actual, clipped = _rate_limited_commands(spec, planned, tick, np.full(n, lmin))
    idle = (actual <= lmin + 1e-12) & (cmds == 0.0)
    cmds[idle] = -vmax
    params = {"tip_margin_m": tip_margin, "tip_time_s": tip_time, "settle_time_s": settle_time,
              "lookahead_m": la, "goal_tolerance_m": tol, "tie_tolerance": tie_tolerance,
              "max_steps": max_steps}
    meta = {"method": "discrete", "reference": "Wagenknecht & Apostolopoulos 2010",
            "path": _path_meta(path), "plan": params,
            "plan_summary": {"steps": len(steps), "reached": reached, "clipped_commands": clipped,
                             "planned_end": rests[-1].tolist(),
                             "mean_step_length_m": float(np.mean(np.linalg.norm(
                                 np.diff(np.array(rests)[:, :2], axis=0), axis=1))) if steps else 0.0}}
    init = {"position": rests[0].tolist(), "orientation": [1.0, 0.0, 0.0, 0.0], "leg_lengths": [lmin] * n}
    g = GaitFile(spec, tick, cmds, actual, init, meta)
    return DiscretePlan(g, steps, np.array(rests), reached, params)


def _nominal_step(spec: RobotSpec) -> float:
    """Twice the in-radius of the reset support triangle of foot centres [m] (a face-to-face step less
    the foot spheres' rolling; used for defaults)."""
    d = spec.leg_directions
    down = np.argsort(d[:, 2])[:3]
    f = d[down] * (spec.leg_length_min - spec.foot_radius)
    a = float(np.mean(np.linalg.norm(f - np.roll(f, 1, axis=0), axis=1)))
    return a / math.sqrt(3.0)


def discrete_gait(spec: RobotSpec, path: Route, tick_period: float = 0.01, **kw: Any) -> GaitFile:
    """The manual discrete gait as a gait file (see ``discrete_plan`` for the parameters)."""
    return discrete_plan(spec, path, tick_period, **kw).gait
