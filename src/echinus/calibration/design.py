"""Designed calibration runs (``echinus calibrate --plan``, docs/calibration.md "Designed runs").

Two ordinary S runs leave the fit starved of the very parameters the open-loop gait needs (leg gains,
mu_s): most of their windows show a robot resting while the law waits, and a leg that is in the air
in every window has no say in the residual. The plan is a manoeuvre chosen for its Fisher information:

- probes: while the robot rests on a face, one or two of the legs under it extend by a part of the
  stroke at full duty, hold, and retract to the stop. The attitude change in the window is the leg's
  gain x duty x time over the foot spacing, so the gains show in the IMU; the feet that push sideways
  against friction and the centre that shifts show mu_s, k_n and (through the camera) the IMU's yaw.
  The retraction ends at the stop, so the leg lengths integrated from the commands are exact again.
- rolls: a leg under the robot extends to the stop and tips it onto another face (so other legs
  come under it), then every leg retracts to its stop.

The information of a candidate is that of the calibration's own residual (calibration.problem): the
multiple-shooting Jacobian at the nominal model by the fit's finite differences, J^T J (the residual is
in units of the prototype's sensor noise, 1 deg and 1 cm, so J^T J is the Fisher information), less
what each window's start attitude error (a nuisance per window, prior START_SD) can explain. The
plan is built greedily on the nominal model: at each face the probe that adds most to
log det(I + D F D) per second (D: the target standard deviations, so D F D >= I means every parameter
within its target at the Cramer-Rao bound), up to ``PER_FACE`` probes, then the roll onto the face whose
legs are least known, until the time budget is spent. The plan's final information is then computed
from the whole planned run exactly as ``echinus calibrate`` would window it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.calibration import fit as fitting
from echinus.calibration.fit import STEP, CountingResidual, param_kind
from echinus.calibration.logs import RunLog, Window, choose_windows
from echinus.calibration.problem import SIGMA_ATT, Params, Problem, param_names
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import Run
from echinus.control.sensors import SensorConfig
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import DEFAULT_DT, World
from echinus.util import files
from echinus.util import validation as v
from echinus.util.meta import __version__
from echinus.util.quat import quat_exp, quat_mul, quat_to_matrix

PLAN_OUTPUTS = ("gait.csv", "gait.json", "plan.json", "plan.md")


# target standard deviations of theta (calibration.problem) that scale the design criterion: a plan with
# min eig(D F D) >= 1 has every parameter within its target at the Cramer-Rao bound
TARGET_SD = {"mu_s": 0.01, "k_n": 0.1, "gain": 0.0025, "imu_yaw_offset": math.radians(0.5),
             "imu_yaw_rate": math.radians(0.5) / 60.0}


LEAD_S = 1.0  # [s] rest at the start of a probe: the window starts there, and its start attitude is fitted to
# the IMU over the rest before it (calibration.logs.rest_attitude, up to 1 s): after a shorter rest that fit
# reaches back into the previous retraction and the start is off by a degree or more


HOLD_S = 0.5  # [s] legs held extended before the retraction


PER_FACE = 2  # probes at most on one face before a roll


NEED_CAP = 0.1  # a leg's gain sd counted at most this much when choosing where to roll (an unseen leg: the cap)


AMPLITUDES = (1.0,)  # probe extensions tried, as fractions of the longest that fits one window (the
# information grows with the square of the tilt, so the longest always won when 0.5 was tried as well)


TIP = math.radians(30.0)  # [rad] attitude change that marks a roll (a probe that tips is refused)


START_SD = math.radians(0.4)  # [rad] per axis: the error of a window's start attitude fitted to 1 s of rest at the
# prototype's 1 deg IMU noise (docs/calibration.md measured 0.52 deg median over shorter rests)


ROLL_TILT = math.radians(3.0)  # [rad] calibrate --roll-tilt for a plan: a probe tilts ~0.5 deg per 50 ms, a roll
# far more, and the prototype's IMU noise (1 deg) puts two 50 ms averages 2 deg apart every ~50th time


THROUGH_TILT = math.radians(30.0)  # [rad] calibrate --roll-tilt for a plan windowed through its rolls
# (design(through_rolls=True)): a roll changes two 50 ms averages by 5.1 deg at most (the nominal plan; the
# prototype IMU adds about 1), so no window ends at one


@dataclass
class Segment:
    kind: str  # "rest", "probe" or "roll"
    legs: tuple[int, ...]
    start_s: float
    duration_s: float
    amplitude_m: float = 0.0
    gain_logdet: float = 0.0  # the design criterion it added (predicted from the segment alone)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "legs": list(self.legs), "start_s": round(self.start_s, 6),
                "duration_s": round(self.duration_s, 6), "amplitude_m": self.amplitude_m,
                "criterion_gain": self.gain_logdet}


@dataclass
class Plan:
    robot: RobotSpec
    contact: ContactParams
    tick: float
    dt: float
    commands: NDArray[np.float64]  # (K, N) [m/s]
    legs: NDArray[np.float64]  # (K, N) [m] at the end of each tick, nominal model
    initial: dict[str, Any]
    segments: list[Segment]
    window_s: float
    info: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))  # Fisher information (n+4)^2
    windows: int = 0
    dropped: int = 0
    # the sum of the chosen probes' information, each computed alone (``info``: the whole run as windowed)
    predicted: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 0)))
    still_s: float = 0.0  # [s] calibrate --still for this plan (design(settle_s=...); 0: off)
    roll_tilt: float = ROLL_TILT  # [rad] calibrate --roll-tilt for this plan (THROUGH_TILT: through the rolls)

    @property
    def duration(self) -> float:
        return len(self.commands) * self.tick

    def gait(self) -> GaitFile:
        meta = {"plan": {"kind": "calibration plan", "window_s": self.window_s, "windows": self.windows},
                "plant": "nominal", "dt_s": self.dt, "seed": 0, "generation_outcome": "plan"}
        return GaitFile(self.robot, self.tick, self.commands.copy(), self.legs.copy(), self.initial, meta)


# -------------------------------------------------------------------------- information
def targets(n: int) -> NDArray[np.float64]:
    return np.array([TARGET_SD[param_kind(k)] for k in param_names(n)])


def window_rows(pb: Problem) -> list[int]:
    """The number of residual rows of each window, in the order of Problem.residuals."""
    out = []
    for j, w in enumerate(pb.windows):
        rows = w.start + pb.att_k[j] + 1
        out.append(3 * int(np.count_nonzero(rows < pb.logs[w.run].ticks)) + 2 * len(pb.cam_k[j]))
    return out


def jacobian(pb: Problem) -> NDArray[np.float64]:
    """d residual / d theta at the nominal model (theta = 0) over the fit block (n + 4 parameters), by
    the fit's own forward differences (calibration.fit.STEP)."""
    n = pb.n
    names = param_names(n, extra=True)
    steps = np.array([STEP[param_kind(k)] for k in names])
    return fitting.jacobian(CountingResidual(pb, None), np.zeros(len(names)), list(range(n + 4)), steps)


def information_per_run(logs: list[RunLog], windows: list[Window], contact: ContactParams,
                        threads: int = 0, start_physics: bool = False) -> list[NDArray[np.float64]]:
    """J^T J of each run's windows: ``information_per_window`` summed over each run's windows, in order."""
    n = logs[0].robot.n_legs
    out = [np.zeros((n + 4, n + 4)) for _ in logs]
    for w, F in zip(windows, information_per_window(logs, windows, contact, threads, start_physics), strict=True):
        out[w.run] += F
    return out


def information_per_window(logs: list[RunLog], windows: list[Window], contact: ContactParams,
                           threads: int = 0, start_physics: bool = False) -> list[NDArray[np.float64]]:
    """J^T J of each window (the order of ``windows``), all simulated in one batch, with each
    window's start attitude error (prior sd START_SD per axis) eliminated as a nuisance (Schur
    complement), so that a parameter is not credited with what a start error explains. By default the
    error only shifts the window's measured attitudes (a constant offset); ``start_physics`` also
    simulates its effect on the motion (3 more simulations per window): near a tipping edge a start
    error of a fraction of a degree changes the outcome, and the information there is not usable."""
    n = logs[0].robot.n_legs
    out: list[NDArray[np.float64]] = []
    if not windows:
        return out
    pb = Problem(logs, windows, contact, threads)
    J = jacobian(pb)
    rows = window_rows(pb)
    cols: list[NDArray[np.float64]] = []
    if start_physics:
        nominal = Params(contact.mu_s, contact.k_n, np.ones(n), 0.0, 0.0)
        eps = math.radians(0.1)
        base = pb.starts
        r0 = pb.residuals([nominal])[0]
        try:
            for axis in np.eye(3):
                tilt = quat_exp(eps * axis)
                pb.starts = [(quat_mul(tilt, q), xy) for q, xy in base]
                cols.append((pb.residuals([nominal])[0] - r0) / eps)
        finally:
            pb.starts = base
    r0 = 0
    for j, (w, m) in enumerate(zip(pb.windows, rows, strict=True)):
        Jw = J[r0:r0 + m]
        if start_physics:
            Js = np.stack([c[r0:r0 + m] for c in cols], axis=1)  # (m, 3) per rad of start tilt
            B = Js.T @ Jw
            C = Js.T @ Js + np.eye(3) / START_SD**2
            out.append(Jw.T @ Jw - B.T @ np.linalg.solve(C, B))
        else:
            # the offset shifts every attitude sample alike: the attitude rows summed per axis
            k = 3 * int(np.count_nonzero(w.start + pb.att_k[j] + 1 < pb.logs[w.run].ticks))
            A = Jw[:k].reshape(-1, 3, Jw.shape[1]).sum(axis=0)  # (3, P)
            out.append(Jw.T @ Jw - (A.T @ A) / (k // 3 + (SIGMA_ATT / START_SD) ** 2))
        r0 += m
    return out


def criterion(F: NDArray[np.float64], d: NDArray[np.float64]) -> float:
    """log det(I + D F D): the D-optimal criterion in target units (a prior of one target sd)."""
    A = F * d[:, None] * d[None, :] + np.eye(len(d))
    return float(np.linalg.slogdet(A)[1])


def crb(F: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cramer-Rao standard deviations of theta (inf where the information is singular in that direction)."""
    w, V = np.linalg.eigh(F)
    ok = w > 1e-9 * max(float(w.max()), 1e-300)
    cov = (V[:, ok] / w[ok]) @ V[:, ok].T
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    null = np.abs(V[:, ~ok]).max(axis=1) > 1e-6 if np.any(~ok) else np.zeros(len(w), dtype=bool)
    sd[null] = math.inf
    return np.asarray(sd)


def block_min_eig(F: NDArray[np.float64], idx: list[int]) -> float:
    """Smallest eigenvalue of the information about parameters ``idx`` with the others unknown (the
    Schur complement): what the data say about them after the other parameters took their share."""
    rest = [i for i in range(len(F)) if i not in idx]
    A = F[np.ix_(idx, idx)]
    if rest:
        B, C = F[np.ix_(idx, rest)], F[np.ix_(rest, rest)]
        A = A - B @ np.linalg.pinv(C) @ B.T
    return float(np.linalg.eigvalsh(0.5 * (A + A.T))[0])


# -------------------------------------------------------------------------- the nominal simulation
def synthetic_log(robot: RobotSpec, terrain: Terrain, dt: float, tick: float, commands: NDArray[np.float64],
                  orientation: NDArray[np.float64], position: NDArray[np.float64],
                  leg_start: NDArray[np.float64], camera_rate: float, source: str = "plan") -> RunLog:
    """A run as calibrate reads it, recorded with perfect sensors (the design's Jacobian needs only the
    prediction; the measured start is then the true one): ``orientation``/``position`` (K, .) at each
    tick's start, camera frames at ``camera_rate`` captured at the tick's start."""
    K = len(commands)
    t = np.arange(K) * tick
    kt = np.floor(t * camera_rate + 1e-9)
    new = np.concatenate([[True], np.diff(kt) > 0])
    cam = np.full((K, 2), np.nan)
    cam[new] = position[new, :2]
    ctime = np.where(new, t, np.nan)
    return RunLog(source, tick, np.asarray(commands, dtype=np.float64), np.asarray(orientation), cam, ctime, robot,
                  terrain, dt, {}, np.asarray(leg_start, dtype=np.float64))


def _simulate(world: World, commands: NDArray[np.float64], steps: int) -> tuple[NDArray[np.float64], ...]:
    """Tick by tick: (orientation, position) at each tick's start, leg lengths at its end."""
    K, n = commands.shape
    ori, pos, legs = np.empty((K, 4)), np.empty((K, 3)), np.empty((K, n))
    for k in range(K):
        s = world.state
        ori[k], pos[k] = s.orientation, s.position
        world.step(commands[k], steps)
        legs[k] = world.state.leg_lengths
    return ori, pos, legs


def ground_legs(robot: RobotSpec, world: World, count: int = 3) -> list[int]:
    """The ``count`` legs whose feet are lowest (the face the robot rests on)."""
    s = world.state
    R = quat_to_matrix(s.orientation)
    u = robot.leg_directions
    z = (u[:, 0] * R[2, 0] + u[:, 1] * R[2, 1] + u[:, 2] * R[2, 2]) * s.leg_lengths
    return [int(i) for i in np.argsort(z, kind="stable")[:count]]


def probe_commands(robot: RobotSpec, tick: float, legs: tuple[int, ...], amplitude: float,
                   length_ticks: int) -> NDArray[np.float64]:
    """A probe of ``length_ticks``: rest LEAD_S, extend ``legs`` by ``amplitude`` at full duty, hold
    HOLD_S, retract at full duty 20 % longer than the extension (so the leg ends at its stop whatever
    its gain within -17 %), rest to the end."""
    n, vmax = robot.n_legs, robot.leg_speed
    lead, ext, hold = round(LEAD_S / tick), round(amplitude / vmax / tick), round(HOLD_S / tick)
    back = int(math.ceil(1.2 * ext))
    need = lead + ext + hold + back + 1
    K = length_ticks * int(math.ceil(need / length_ticks))  # whole window periods: the next probe starts with one
    u = np.zeros((K, n))
    for i in legs:
        u[lead:lead + ext, i] = vmax
        u[lead + ext + hold:lead + ext + hold + back, i] = -vmax
    return u


def roll_commands(robot: RobotSpec, tick: float, leg: int, rest_s: float = 0.5) -> NDArray[np.float64]:
    """Extend ``leg`` to its stop (tipping the robot over onto the next face), rest. The leg, now in the
    air, is retracted to its stop during the segments that follow (``design``: ``pending``), so its
    length is exact again whatever its gain."""
    n, vmax = robot.n_legs, robot.leg_speed
    full = int(math.ceil(1.1 * (robot.leg_length_max - robot.leg_length_min) / vmax / tick))
    u = np.zeros((full + round(rest_s / tick), n))
    u[:full, leg] = vmax
    return u


def _tilt_change(ori: NDArray[np.float64]) -> float:
    q0 = ori[0]
    c = np.abs(ori @ q0)
    return float(2.0 * np.arccos(np.clip(c.min(), -1.0, 1.0)))


# -------------------------------------------------------------------------- the design
def design(robot: RobotSpec | None = None, contact: ContactParams | None = None, budget_s: float = 120.0,
           window_s: float = 6.0, dt: float = DEFAULT_DT, sensors: SensorConfig | None = None,
           threads: int = 0, progress: Any = None, settle_s: float = 0.0, through_rolls: bool = False) -> Plan:
    """The plan, built greedily on the nominal model (module docstring). ``settle_s`` [s] (0: off, the plan
    of before): a rest that long before every probe that follows a probe and before every roll, the first
    probe after a roll started only once the nominal robot has been still that long, and the plan fitted
    with ``calibrate --still settle_s``, so that every window starts from rest as the fit simulates it
    (docs/calibration.md "The settling"). ``through_rolls``: the same commands, fitted with windows that run
    through the rolls (``calibrate --roll-tilt 30``, THROUGH_TILT): the tip and the landing carry most of the
    information about mu_s and the gains (docs/calibration.md "Windows through the rolls"); the plan's
    bounds are those of that windowing."""
    from echinus.sim.model_table import gained_world

    robot = robot if robot is not None else RobotSpec.paper12()
    contact = contact if contact is not None else ContactParams()
    sensors = sensors if sensors is not None else SensorConfig()
    budget_s = v.in_range(budget_s, "--budget", 10.0, 600.0, unit="s")
    window_s = v.in_range(window_s, "--window", 2.0, 10.0, unit="s")
    settle_s = v.in_range(settle_s, "--settle", 0.0, 5.0, unit="s")
    tick = 1.0 / sensors.imu_rate
    steps = int(round(tick / dt))
    if steps < 1 or abs(steps * dt - tick) > 1e-9:
        raise v.ConfigError(f"sensors.imu_rate = {sensors.imu_rate:g} Hz: its period must be a whole number of "
                            f"steps of dt = {dt:g} s")
    n, terrain, vmax = robot.n_legs, Terrain.flat(), robot.leg_speed
    d = targets(n)
    lag = max(1, int(round(0.05 / tick)))
    period = int(round(window_s / tick)) + lag  # choose_windows tiles a long rest with windows this far apart
    # the longest probe that fits one window: lead + extension + hold + 1.2 x extension (the retraction)
    amp_max = round(max(0.0, (period - lag) * tick - LEAD_S - HOLD_S) / 2.2 * vmax, 3)
    if amp_max < 0.01:
        raise v.ConfigError(f"--window {window_s:g} s: too short for a probe (needs > {LEAD_S + HOLD_S + 0.4:.2f} s)")
    full = int(math.ceil(1.1 * (robot.leg_length_max - robot.leg_length_min) / vmax / tick))
    world = gained_world(robot, terrain, contact, np.ones(n), dt)
    init = {"position": [0.0, 0.0, robot.rest_height()], "orientation": [1.0, 0.0, 0.0, 0.0],
            "leg_lengths": [robot.leg_length_min] * n}
    world.reset(tuple(init["position"]), np.array(init["orientation"]), np.array(init["leg_lengths"]))
    cmds: list[NDArray[np.float64]] = []
    hist: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
    segs: list[Segment] = []
    F = np.zeros((n + 4, n + 4))
    t = 0.0
    pre = round(0.3 / tick)  # rest before each candidate's window, for its measured start
    pend: dict[int, NDArray[np.float64]] = {}  # commands still owed by a leg in the air (a roll's leg)

    def overlay(u: NDArray[np.float64]) -> NDArray[np.float64]:
        u = u.copy()
        for i, q in pend.items():
            m = min(len(q), len(u))
            u[:m, i] = q[:m]
        return u

    def add(kind: str, legs: tuple[int, ...], u: NDArray[np.float64], amp: float = 0.0, gain: float = 0.0) -> None:
        nonlocal t, pend
        o, p, _ = _simulate(world, u, steps)
        pend = {i: q[len(u):] for i, q in pend.items() if len(q) > len(u)}
        cmds.append(u)
        hist.append((o, p))
        segs.append(Segment(kind, legs, t, len(u) * tick, amp, gain))
        t += len(u) * tick

    def roll(w0: World, leg: int) -> tuple[NDArray[np.float64], World, int]:
        """A roll over the edge opposite ``leg`` from ``w0``: (its commands up to the tip + 0.5 s, the world
        after them, the tick of the tip); the leg's retraction is left to ``pend``."""
        w = w0.copy()
        u = overlay(np.zeros((full + round(0.5 / tick), n)))
        u[:full, leg] = vmax
        o, _, _ = _simulate(w, u, steps)
        c = np.abs(o @ o[0])
        tipped = np.flatnonzero(2.0 * np.arccos(np.clip(c, -1.0, 1.0)) > TIP)
        k = int(tipped[0]) if tipped.size else len(u)
        ext = min(full, k + round(0.5 / tick))
        u = overlay(np.zeros((ext, n)))
        u[:, leg] = vmax
        w = w0.copy()
        _simulate(w, u, steps)
        return u, w, k

    def first_window(u: NDArray[np.float64], after: int) -> int:
        """Ticks from now to calibrate's first window start at or after ``after`` ticks from now, when the
        commands ``u`` are run from now (choose_windows on the run so far plus ``u``)."""
        w = world.copy()
        o, p, _ = _simulate(w, u, steps)
        now = sum(len(x) for x in cmds)
        log = synthetic_log(robot, terrain, dt, tick, np.vstack(cmds + [u]), np.vstack([h[0] for h in hist] + [o]),
                            np.vstack([h[1] for h in hist] + [p]), np.array(init["leg_lengths"]),
                            sensors.camera_rate)
        starts = [x.start - now for x in choose_windows([log], window_s, 10_000, roll_tilt=ROLL_TILT,
                                                        still_s=settle_s)
                  if x.start >= now + after]
        return starts[0] if starts else after

    settle = int(round(settle_s / tick))
    add("rest", (), np.zeros((2 * lag + settle, n)))  # choose_windows' first window starts 2 x 50 ms in
    first_gain, roll_s = math.inf, 0.0
    while t < budget_s:
        for j in range(PER_FACE):
            below = ground_legs(robot, world)
            cands = ([(a,) for a in below] + [(a, b) for i, a in enumerate(below) for b in below[i + 1:]]
                     + [tuple(sorted(below))])
            logs, wins, keep = [], [], []
            for legs in cands:
                for f in AMPLITUDES:
                    u = overlay(probe_commands(robot, tick, legs, f * amp_max, period))
                    w = world.copy()
                    rest = overlay(np.zeros((pre, n)))
                    o1, p1, _ = _simulate(w, rest, steps)
                    o2, p2, _ = _simulate(w, u, steps)
                    if _tilt_change(o2) > TIP:  # it tipped over: not a probe
                        continue
                    logs.append(synthetic_log(robot, terrain, dt, tick, np.vstack([rest, u]), np.vstack([o1, o2]),
                                              np.vstack([p1, p2]), world.state.leg_lengths, sensors.camera_rate))
                    wins += [Window(len(logs) - 1, pre + m * period, period - lag) for m in range(len(u) // period)]
                    keep.append((legs, f * amp_max, u))
            if not keep:
                break
            infos = information_per_run(logs, wins, contact, threads)
            base = criterion(F, d)
            rate = [(criterion(F + Fi, d) - base) / (len(u) * tick) for Fi, (_, _, u) in zip(infos, keep, strict=True)]
            best = int(np.argmax(rate))
            if progress is not None:
                progress.update(1)
            # roll on while a leg has never been under the robot, and then when a new face promises more per
            # second (its first probe's rate, paid with a roll)
            unseen = bool(np.any(np.diag(F)[2:2 + n] <= 0.0))
            if j > 0 and (unseen or rate[best] < first_gain / (len(keep[best][2]) * tick + roll_s)):
                break
            legs, amp, u = keep[best]
            F = F + infos[best]
            if j > 0 and settle:
                add("rest", (), overlay(np.zeros((settle, n))))
            add("probe", legs, u, amp, rate[best] * len(u) * tick)
            if j == 0:
                first_gain = rate[best] * len(u) * tick
            if t >= budget_s:
                break
        if t >= budget_s:
            break
        if settle:
            add("rest", (), overlay(np.zeros((settle, n))))
        # roll onto the face whose legs are least known, looking two rolls ahead (a roll over an edge
        # brings one new leg under the robot)
        sd = np.minimum(1.0 / np.sqrt(np.maximum(np.diag(F)[2:2 + n], 1e-300)), NEED_CAP)

        def options(w0: World, sd: NDArray[np.float64] = sd) -> list[tuple[int, NDArray[np.float64], World, int,
                                                                           float]]:
            here, out = set(ground_legs(robot, w0)), []
            for leg in sorted(here):
                u, w, k = roll(w0, leg)
                face = set(ground_legs(robot, w))
                if face != here:
                    out.append((leg, u, w, k, float(sum(sd[i] for i in face))))
            return out

        best_opt, best_score = None, -1.0
        for leg, u, w, k, score in options(world):
            ahead = max((o[-1] for o in options(w)), default=0.0)
            if score + 0.5 * ahead > best_score:
                best_opt, best_score = (leg, u, w, k), score + 0.5 * ahead
        if best_opt is None:
            break
        leg, u, _, k = best_opt
        # the roll's segment runs to the first window after the tip; the leg's extension and retraction in
        # the air run on under the next probes
        back = int(math.ceil(1.2 * len(u)))
        hyp = overlay(np.zeros((len(u) + back + 2 * period, n)))
        hyp[:, leg] = 0.0
        hyp[:len(u), leg] = vmax
        hyp[len(u):len(u) + back, leg] = -vmax
        m = first_window(hyp, k + 1)
        pend.pop(leg, None)
        add("roll", (leg,), hyp[:m])
        if m < len(u) + back:
            pend[leg] = hyp[m:len(u) + back, leg].copy()
        roll_s = m * tick
    if pend:  # the last roll's leg back to its stop
        add("rest", (), overlay(np.zeros((max(len(q) for q in pend.values()), n))))
    commands = np.vstack(cmds)
    plan = Plan(robot, contact, tick, dt, commands, np.zeros_like(commands), init, segs, window_s, still_s=settle_s,
                roll_tilt=THROUGH_TILT if through_rolls else ROLL_TILT)
    plan.predicted = F
    finish(plan, sensors, threads)
    return plan


def finish(plan: Plan, sensors: SensorConfig, threads: int = 0) -> None:
    """Simulate the whole plan on the nominal model and compute its information as calibrate windows it
    (choose_windows, then the start screen)."""
    from echinus.sim.model_table import gained_world

    r, n = plan.robot, plan.robot.n_legs
    w = gained_world(r, Terrain.flat(), plan.contact, np.ones(n), plan.dt)
    w.reset(tuple(plan.initial["position"]), np.array(plan.initial["orientation"]),
            np.array(plan.initial["leg_lengths"]))
    ori, pos, legs = _simulate(w, plan.commands, int(round(plan.tick / plan.dt)))
    plan.legs = legs
    log = synthetic_log(r, Terrain.flat(), plan.dt, plan.tick, plan.commands, ori, pos,
                        np.array(plan.initial["leg_lengths"]), sensors.camera_rate)
    plan.info, plan.windows, plan.dropped = run_information(log, plan.contact, plan.window_s, threads,
                                                            roll_tilt=plan.roll_tilt, still_s=plan.still_s)


def run_information(log: RunLog, contact: ContactParams, window_s: float, threads: int = 0,
                    per_run: int = 10_000, start_physics: bool = False,
                    roll_tilt: float = ROLL_TILT, still_s: float = 0.0) -> tuple[NDArray[np.float64], int, int]:
    """The Fisher information of one run (perfect sensors) as ``echinus calibrate`` windows and screens
    it; returns (F, windows kept, windows dropped by the start screen)."""
    wins = choose_windows([log], window_s, per_run, roll_tilt=roll_tilt, still_s=still_s)
    pb = Problem([log], wins, contact, threads)
    nominal = Params(contact.mu_s, contact.k_n, np.ones(pb.n), 0.0, 0.0)
    flip = pb.start_sensitive(nominal)
    kept = [w for w, f in zip(wins, flip, strict=True) if not f]
    if len(kept) < 3:
        kept = wins
    F = information_per_run([log], kept, contact, threads, start_physics)[0]
    return F, len(kept), len(wins) - len(kept)


# -------------------------------------------------------------------------- files
def plan_json(plan: Plan) -> dict[str, Any]:
    n = plan.robot.n_legs
    names = param_names(n)
    sd = crb(plan.info)
    d = targets(n)
    Fd = plan.info * d[:, None] * d[None, :]
    gains = list(range(2, 2 + n))
    return {
        "echinus": __version__, "format": "echinus-calibration-plan", "version": 1,
        "duration_s": plan.duration, "tick_s": plan.tick, "rows": len(plan.commands),
        "calibrate": {"window_s": plan.window_s, "windows": plan.windows, "dropped_by_start_screen": plan.dropped,
                      "roll_tilt_deg": math.degrees(plan.roll_tilt),
                      "still_xy": True, **({"still_s": plan.still_s} if plan.still_s else {}),
                      "command": f"echinus calibrate RUN --window {plan.window_s:g} --windows {plan.windows + 10} "
                                 f"--roll-tilt {math.degrees(plan.roll_tilt):g} --still-xy"
                                 + (f" --still {plan.still_s:g}" if plan.still_s else "")},
        "identifies": names,
        "cramer_rao_sd": {k: (float(s) if math.isfinite(s) else None) for k, s in zip(names, sd, strict=True)},
        "cramer_rao_note": "theta units (calibration.problem): ln mu_s, ln k_n (relative), gains (absolute), "
                           "imu_yaw_offset [rad], imu_yaw_rate [rad/s]; at the prototype's sensor noise "
                           "(1 deg IMU, 1 cm camera), each window's start attitude an unknown offset known "
                           f"to {math.degrees(START_SD):g} deg per axis",
        "target_sd": dict(zip(names, d.tolist(), strict=True)),
        "criterion": {"log_det_I_plus_DFD": criterion(plan.info, d),
                      "min_eig_DFD": float(np.linalg.eigvalsh(Fd)[0]),
                      "min_eig_gains_schur": block_min_eig(plan.info, gains)},
        "segments": [s.to_dict() for s in plan.segments],
        "information": plan.info.tolist(),
    }


def plan_md(plan: Plan, js: dict[str, Any]) -> str:
    lines = [f"# Calibration plan (echinus {__version__})", "",
             f"{plan.duration:.1f} s, {sum(s.kind == 'probe' for s in plan.segments)} probes on "
             f"{1 + sum(s.kind == 'roll' for s in plan.segments)} faces, "
             f"{sum(s.kind == 'roll' for s in plan.segments)} rolls. Deploy `gait.csv` open loop "
             "(`echinus robot --gait`), record the robot's IMU and camera, then:", "",
             f"    {js['calibrate']['command']}", "",
             "Cramer-Rao standard deviations at the nominal model (the prototype's sensor noise; each window's "
             f"start attitude known to {math.degrees(START_SD):g} deg, a nuisance per window):",
             "", "| parameter | CRB sd | target sd |", "|---|---|---|"]
    for k, s in js["cramer_rao_sd"].items():
        unit = "" if k.startswith("leg_gain") or k in ("imu_yaw_offset", "imu_yaw_rate") else " (relative)"
        lines.append(f"| {k} | {'unbounded' if s is None else f'{s:.3g}'}{unit} | {js['target_sd'][k]:.3g} |")
    lines += ["", "| # | kind | legs | start [s] | duration [s] | amplitude [m] |", "|---|---|---|---|---|---|"]
    for i, s in enumerate(plan.segments):
        lines.append(f"| {i} | {s.kind} | {', '.join(map(str, s.legs))} | {s.start_s:.2f} | {s.duration_s:.2f} | "
                     f"{s.amplitude_m:g} |")
    return "\n".join(lines) + "\n"


def write_plan(plan: Plan, out: str | Path) -> list[Path]:
    """DIR/gait.csv + gait.json (the gait file format of control.gaitfile), plan.json, plan.md: staged
    and moved in together."""
    outp = files.check_out_dir(out, outputs=PLAN_OUTPUTS)
    js = plan_json(plan)
    with files.staged_dir(outp, owned=PLAN_OUTPUTS) as tmp:
        plan.gait()._write(tmp / "gait.csv")
        files.write_json(tmp / "plan.json", js)
        files.write_text(tmp / "plan.md", plan_md(plan, js))
    return [outp / p for p in PLAN_OUTPUTS]


# -------------------------------------------------------------------------- recording
def record(plant: Any, gait: GaitFile, sensors: SensorConfig, seed: int) -> Run:
    """Deploy ``gait`` open loop on ``plant`` and record what a robot records: the IMU reading at each
    tick's start and the camera frames that arrived then (the same sensor models and seeds as the closed
    loop, echinus.control.sensors), so calibrate can fit the run."""
    steps = int(round(gait.tick_period / plant.dt))
    if steps < 1 or abs(steps * plant.dt - gait.tick_period) > 1e-9:
        raise v.ConfigError(f"gait tick_period = {gait.tick_period:g} s is not a whole number of plant steps "
                            f"(dt = {plant.dt:g} s)")
    imu, camera = sensors.build(seed)
    plant.reset(**gait.initial)
    K, n = gait.commands.shape
    rec = {"time": np.empty(K), "position": np.empty((K, 3)), "orientation": np.empty((K, 4)),
           "legs": np.empty((K, n)), "imu": np.empty((K, 4)), "camera": np.full((K, 2), np.nan)}
    for k in range(K):
        tk = k * gait.tick_period
        st = plant.state
        frame = camera.read(tk, st.position)
        if frame is not None:
            rec["camera"][k] = frame.value
        reading = imu.read(tk, st.orientation)
        rec["imu"][k] = reading.value if reading is not None else np.nan
        plant.step(gait.commands[k], steps)
        s2 = plant.state
        rec["time"][k], rec["position"][k], rec["orientation"][k], rec["legs"][k] = (s2.time, s2.position,
                                                                                     s2.orientation, s2.leg_lengths)
    return Run(rec["time"], rec["position"], rec["orientation"], rec["legs"], gait.commands.copy(),
               np.full(K, np.nan), rec["imu"], rec["camera"], "timeout", dict(gait.initial), gait.tick_period)


__all__ = ["PLAN_OUTPUTS", "THROUGH_TILT", "Plan", "Segment", "block_min_eig", "crb", "criterion", "design",
           "information_per_run", "information_per_window",
           "record", "run_information", "synthetic_log", "write_plan"]
