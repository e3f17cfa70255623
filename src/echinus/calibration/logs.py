"""Recorded runs as a calibration sees them: only what a real robot records.

A run folder (``echinus run``; docs/formats.md) holds trajectory.csv and summary.json. Of the CSV the
calibration reads the tick times ``t`` [s], the commands ``cmd_i`` [m/s], the IMU attitudes
``imu_quat_0..3`` (w, x, y, z; the reading at each tick's start) and the camera positions
``camera_0..1`` [m] (nan where no frame arrived at that tick). The simulator's true state columns
(pos_*, quat_*, leg_*) are never read. summary.json supplies the robot, terrain, dt and sensor timing
(the setup a person would write down), or the defaults where it has none.

Multiple shooting (docs/calibration.md): a run is cut into short windows starting at quasi-static
instants; each window is re-initialised from the measured state (camera x, y; IMU attitude; leg lengths
integrated from the commands; height from resting contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.sensors import SensorConfig
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import DEFAULT_DT
from echinus.util import exact
from echinus.util import validation as v
from echinus.util.files import read_csv
from echinus.util.quat import quat_exp, quat_mul

MIN_DURATION = 6.0  # [s] of recording below which a run cannot hold a window


MIN_ATTITUDE = 0.5  # fraction of rows that must have an IMU attitude (robot logs: none across telemetry gaps)


STATIC_TILT = math.radians(2.0)  # [rad] attitude change over 50 ms below which the robot is at rest


REST_TILT = STATIC_TILT  # [rad] 50 ms averages this close count as one rest phase (start estimate)


REST_DEGREE = 1  # polynomial in time fitted to the rest phase's readings (1: a slow tilt costs no bias)


REST_MAX_S = 1.0  # [s] of rest before a window that its start attitude is estimated from


STILL_TILT = math.radians(0.5)  # [rad] ``choose_windows(still_s=S)``: the means of the two halves of the last S
# seconds' IMU readings this close count as still (S = 1 s at 100 Hz and 1 deg noise: 0.2 deg sd per axis of their
# difference; a robot still settling at 1 deg/s or more is refused)


@dataclass
class RunLog:
    """One recorded run. ``time[k]`` is the end of tick k; ``imu[k]`` the attitude read at its start;
    ``camera[k]`` the frame that arrived at its start, captured at ``camera_time[k]`` [s]."""

    source: str
    tick: float  # [s] control period
    commands: NDArray[np.float64]  # (T, N) [m/s]
    imu: NDArray[np.float64]  # (T, 4)
    camera: NDArray[np.float64]  # (T, 2) [m], nan where none
    camera_time: NDArray[np.float64]  # (T,) [s] capture time, nan where none
    robot: RobotSpec
    terrain: Terrain
    dt: float
    summary: dict[str, Any]
    leg_start: NDArray[np.float64] | None = None  # (N,) [m] lengths at the log's start where known (robot logs)

    @property
    def ticks(self) -> int:
        return len(self.commands)


def load_run(folder: str | Path, robot: RobotSpec | None = None) -> RunLog:
    """Read a run folder, or its MCAP file (``echinus export --mcap``); ``robot`` (if given) must match its
    leg count. Bad logs raise ConfigError naming the file and column."""
    d = Path(folder)
    if d.suffix == ".mcap" and d.is_file():  # the folder made again from the MCAP, then read as one
        import tempfile

        from echinus.hw.mcap_log import read_mcap

        with tempfile.TemporaryDirectory(prefix="echinus-mcap-") as tmp:
            log = load_run(read_mcap(d, Path(tmp) / "run"), robot)
        log.source = str(d)
        return log
    csv, js = d / "trajectory.csv", d / "summary.json"
    if not csv.is_file():
        raise v.ConfigError(f"{csv}: no such file (a run folder holds trajectory.csv and summary.json)")
    if not js.is_file():  # without it the terrain is unknown: a slope run would be fitted as flat ground
        raise v.ConfigError(f"{js}: no such file; a run folder's summary.json says its robot, terrain and dt (without "
                            "it a run on a slope would be fitted as flat ground): copy it in from the run")
    summary = v.load_json(js, "run summary")
    if not isinstance(summary, dict) or not isinstance(summary.get("config", {}), dict):
        raise v.ConfigError(f"{js}: not a run summary (a JSON object with a 'config' table)")
    cfg = summary.get("config", {})
    spec = RobotSpec.from_dict(cfg["robot"], str(js)) if "robot" in cfg else RobotSpec.paper12()
    if robot is not None and spec.n_legs != robot.n_legs:
        raise v.ConfigError(f"{js}: robot has {spec.n_legs} legs; the other runs' robot has {robot.n_legs}")
    terrain = Terrain.from_dict(cfg["terrain"], str(js)) if "terrain" in cfg else Terrain.flat()
    sensors = SensorConfig.from_dict(cfg["sensors"], str(js)) if "sensors" in cfg else SensorConfig()
    run_t = v.table(cfg, "run", f"{js}: config")
    dt = v.in_range(run_t.get("dt", DEFAULT_DT), "config.run.dt", 0.0, 0.01, lo_open=True, source=str(js), unit="s")
    try:
        names, data = read_csv(csv)
    except v.ConfigError:
        raise  # it names the file already
    except ValueError as e:
        raise v.ConfigError(f"{csv}: unreadable ({e})") from None
    col = {n: i for i, n in enumerate(names)}

    def take(keys: list[str]) -> NDArray[np.float64]:
        for k in keys:
            if k not in col:
                raise v.ConfigError(f"{csv}: column {k!r} is missing (needed: t, cmd_0..cmd_{spec.n_legs - 1}, "
                                    "imu_quat_0..3, camera_0..1)")
        return np.asarray(data[:, [col[k] for k in keys]], dtype=np.float64)

    extra = [n for n in names if n.startswith("cmd_") and n[4:].isdigit() and int(n[4:]) >= spec.n_legs]
    if extra:
        raise v.ConfigError(f"{csv}: column {extra[0]!r}: the log has more legs than the robot's {spec.n_legs} "
                            f"(another robot's log?)")
    t = take(["t"])[:, 0]
    cmd = take([f"cmd_{i}" for i in range(spec.n_legs)])
    imu = take([f"imu_quat_{i}" for i in range(4)])
    cam = take(["camera_0", "camera_1"])
    if len(t) < 3:
        raise v.ConfigError(f"{csv}: {len(t)} rows; a calibration needs at least {MIN_DURATION:g} s of recording")
    tick = float(np.median(np.diff(t)))
    if not tick > 0 or len(t) * tick < MIN_DURATION:
        raise v.ConfigError(f"{csv}: column 't' spans {len(t) * max(tick, 0):.2f} s; a calibration needs at "
                            f"least {MIN_DURATION:g} s")
    att_ok = np.all(np.isfinite(imu), axis=1)
    if np.count_nonzero(att_ok) < MIN_ATTITUDE * len(t):
        bad = int(np.flatnonzero(~att_ok)[0])
        raise v.ConfigError(f"{csv}: column 'imu_quat_0' is not finite at row {bad} and in "
                            f"{np.count_nonzero(~att_ok)} of {len(t)} rows (an open-loop replay records no sensors; "
                            "calibrate from closed-loop or robot runs)")
    if not np.all(np.isfinite(cmd)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(cmd), axis=1))[0])
        raise v.ConfigError(f"{csv}: column 'cmd_*' is not finite at row {bad}")
    have = np.isfinite(cam[:, 0]) & np.isfinite(cam[:, 1])
    if np.count_nonzero(have) < 10:
        raise v.ConfigError(f"{csv}: column 'camera_0' has fewer than 10 frames")
    ctime = np.full(len(t), np.nan)
    if "camera_t" in col:  # capture times on the log's clock (robot runs: echinus.hw.runlog)
        ct = data[:, col["camera_t"]]
        if not np.all(np.isfinite(ct[have])):
            bad = int(np.flatnonzero(~np.isfinite(ct) & have)[0])
            raise v.ConfigError(f"{csv}: column 'camera_t' is not finite at row {bad}, where camera_0 has a frame")
        # log time 0 is the start of row 0 (t[0] - tick); a frame captured after the tick it arrives in is impossible
        ctime[have] = ct[have] - (t[0] - tick)
        late = np.flatnonzero(have & (ctime > t - t[0] + 1e-6))
        if late.size:
            raise v.ConfigError(f"{csv}: column 'camera_t' at row {int(late[0])} is {ctime[late[0]]:.4f} s, after the "
                                f"start of its tick ({t[late[0]] - t[0]:.4f} s): a frame cannot arrive before its "
                                "capture")
    else:
        start = t - tick  # tick k starts here; the frame read then was captured latency earlier, on the camera clock
        ctime[have] = (np.floor((start[have] - sensors.camera_latency) * sensors.camera_rate + 1e-9)
                       / sensors.camera_rate)
    # robot logs: the firmware's own length estimate at the start (``leg_est_*``; nan until it has seen a
    # stop), since a robot is not always started with its legs retracted
    est = [col.get(f"leg_est_{i}") for i in range(spec.n_legs)]
    leg_start: NDArray[np.float64] | None = None
    if all(e is not None for e in est):
        leg_start = np.clip(data[0, [e for e in est if e is not None]], spec.leg_length_min, spec.leg_length_max)
    return RunLog(str(d), tick, cmd, imu / np.linalg.norm(imu, axis=1, keepdims=True), cam, ctime, spec, terrain,
                  dt, summary, leg_start)


@dataclass(frozen=True)
class Window:
    """Ticks [start, start + length) of run ``run``, simulated from the state measured at ``start``."""

    run: int
    start: int
    length: int


def _mean_quat(q: NDArray[np.float64]) -> NDArray[np.float64]:
    # no BLAS (q @ q[-1], np.linalg.norm): a rest attitude is the same to the last bit on every machine
    p = q * q[-1]
    s = np.sign(((p[:, 0] + p[:, 1]) + p[:, 2]) + p[:, 3])[:, None]
    m = np.sum(q * np.where(s == 0, 1.0, s), axis=0)
    return np.asarray(m / exact.norm(m))


def _angle(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """[rad] between two attitudes; inf where either is unknown (nan: a robot log's telemetry gap), so
    no rest phase or window reaches over a gap."""
    c = abs(exact.dot(a, b))
    return 2.0 * math.acos(min(1.0, c)) if math.isfinite(c) else math.inf


def _static(log: RunLog, a: int, lag: int, tilt: float = STATIC_TILT) -> bool:
    qa, qb = _mean_quat(log.imu[a - 2 * lag:a - lag]), _mean_quat(log.imu[a - lag:a])
    return _angle(qa, qb) < tilt


def _still(log: RunLog, a: int, ticks: int) -> bool:
    """The IMU readings of the ``ticks`` before tick ``a``: the means of their two halves within STILL_TILT."""
    h = ticks // 2
    if a - 2 * h < 0:
        return False
    return _angle(_mean_quat(log.imu[a - 2 * h:a - h]), _mean_quat(log.imu[a - h:a])) < STILL_TILT


def push_onsets(log: RunLog, quiet_s: float) -> NDArray[np.bool_]:
    """Per tick: True where some leg's command turns nonzero after at least ``quiet_s`` [s] of zero commands
    to that leg (a push begins; within a probe the 0.5 s hold between out and back is no onset at 1 s)."""
    c = log.commands != 0.0
    q = max(1, int(round(quiet_s / log.tick)))
    zero = np.vstack([np.zeros((1, c.shape[1]), dtype=np.int64), np.cumsum(~c, axis=0)])  # zero ticks before t
    t = np.arange(len(c))
    lo = np.maximum(t - q, 0)
    quiet = (zero[t] - zero[lo]) == (t - lo)[:, None]  # no command to the leg in the q ticks before t
    return np.asarray(np.any(c & quiet & (t >= 1)[:, None], axis=1))


def choose_windows(logs: list[RunLog], length_s: float, per_run: int, min_s: float = 0.5,
                   margin_s: float = 0.5, roll_tilt: float = STATIC_TILT, still_s: float = 0.0,
                   push_cut_s: float = 0.0) -> list[Window]:
    """Up to ``per_run`` windows of at most ``length_s`` [s] per run, spread evenly. Each starts where the
    IMU shows the robot at rest (two 50 ms averages within STATIC_TILT), since it is re-initialised with
    zero velocity, and ends before the next roll: where the robot tips over, the outcome hangs on a
    fraction of a degree of the measured start (chaos), while the slow phase before it carries the
    sliding and the legs' speeds. A window stops ``margin_s`` [s] before the roll, where the robot is
    not yet balanced on an edge; windows shorter than ``min_s`` are dropped. ``roll_tilt`` [rad]: the
    change between two 50 ms averages that counts as a roll once a window runs (a designed run's probes
    tilt the robot slowly for seconds, and at the prototype's IMU noise two averages differ by more than
    2 deg every ~50th time: ``echinus calibrate --roll-tilt``). ``still_s`` [s] (0: off): a window also
    needs the IMU still over the ``still_s`` before it (``_still``): every window is simulated from rest,
    and a robot still settling after a roll or a retraction starts it with a velocity the simulation does
    not have (docs/calibration.md "The settling"; ``echinus calibrate --still``). ``push_cut_s`` [s] (0: off):
    a window in which some leg has been commanded ends where a push begins (``push_onsets`` with that quiet
    time) and the next window starts there, at rest; one that ends by length just before a push's onset is
    followed by one that starts at it, and an onset passes for still (50 ms into a push the start would
    already miss 0.4 deg of it). Without it the 6 s tiling through the rolls starts windows 0.2-0.3 s into
    a push, where the measured start misses the motion under way and the simulation starts from rest
    (docs/calibration.md "The bias through the rolls"; ``echinus calibrate --push-cut``)."""
    out: list[Window] = []
    for r, log in enumerate(logs):
        n, lag = int(round(length_s / log.tick)), max(1, int(round(0.05 / log.tick)))
        n_min = int(round(min_s / log.tick))
        still = int(round(still_s / log.tick))
        onset = push_onsets(log, push_cut_s) if push_cut_s > 0 else None
        active = np.any(log.commands != 0.0, axis=1)
        found = []
        a = 2 * lag
        while a + n_min + 1 <= log.ticks:
            if not (_static(log, a, lag) and np.isfinite(log.camera[max(0, a - 6 * lag):a, 0]).any()
                    and (still <= 0 or _still(log, a, still) or (onset is not None and onset[a]))):
                a += lag
                continue
            e = a + lag
            cut = -1
            while e < min(a + n, log.ticks - 1) and _static(log, e + lag, lag, roll_tilt):
                if onset is not None:
                    nxt = [t for t in range(e - lag + 1, e + 1) if onset[t] and t > a and active[a:t].any()]
                    if nxt:  # a push begins after the window has had one: it ends, the next one starts here
                        cut = nxt[0]
                        break
                e += lag
            if cut >= 0:
                if cut - a >= n_min:
                    found.append(Window(r, a, cut - a))
                a = cut
                continue
            roll = e < a + n and e < log.ticks - 1
            end = min(e - (int(round(margin_s / log.tick)) if roll else 0), a + n, log.ticks - 1)
            if end - a >= n_min:
                found.append(Window(r, a, end - a))
            a = e + lag
            if onset is not None:  # a push that begins where this window ends: the next window starts with it
                at = np.flatnonzero(onset[e:e + lag + 1])
                a = e + int(at[0]) if at.size else a
        if not found:
            raise v.ConfigError(f"{log.source}/trajectory.csv: no window of {min_s:g} s or more at rest "
                                "(column 'imu_quat_*' never still)")
        pick = np.unique(np.round(np.linspace(0, len(found) - 1, min(per_run, len(found)))).astype(int))
        out += [found[i] for i in pick]
    return out


def rest_attitude(log: RunLog, end: int) -> tuple[NDArray[np.float64], int]:
    """The attitude at tick ``end``'s start estimated from the rest phase before it, and the number of
    IMU readings used. The rest phase runs back in 50 ms blocks while consecutive block averages stay
    within REST_TILT (at most REST_MAX_S [s]); a straight line in time is fitted to the readings'
    rotation vectors and evaluated at ``end``, so the IMU's white noise averages down as about
    2 / sqrt(readings) while a slow tilt of the resting robot (a leg pushing) costs no bias. Phases
    shorter than 0.2 s use the 50 ms average (a line through few points is noisier than the mean)."""
    lag = max(1, int(round(0.05 / log.tick)))
    b = end + 1
    s = max(0, b - lag)
    lo = max(0, b - int(round(REST_MAX_S / log.tick)))
    while s - lag >= lo and _angle(_mean_quat(log.imu[s - lag:s]), _mean_quat(log.imu[s:s + lag])) < REST_TILT:
        s -= lag
    ref = _mean_quat(log.imu[b - lag:b])
    if b - s < int(round(0.2 / log.tick)):
        return ref, b - s
    d = quat_mul(ref * np.array([1.0, -1.0, -1.0, -1.0]), log.imu[s:b])
    d *= np.where(d[:, :1] < 0, -1.0, 1.0)
    rv = 2.0 * d[:, 1:]  # small angles [rad] about the reference
    t = np.arange(s - end, 1, dtype=np.float64)  # ticks, 0 at ``end``
    A = np.stack([t**i for i in range(REST_DEGREE + 1)], axis=1)
    coef = exact.lstsq(A, rv)  # normal equations in fixed order, not LAPACK: same bits on every machine
    q = quat_mul(ref, quat_exp(coef[0]))
    return np.asarray(q / exact.norm(q)), b - s


def measured_start(log: RunLog, w: Window, still_xy: bool = False) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(attitude (4,) estimated from the IMU over the rest phase before the window (``rest_attitude``);
    camera x, y (2,) [m] averaged over the frames captured in the 0.3 s before the window) at the
    window's start. ``still_xy``: only the frames captured within that rest phase, else those of the
    0.1 s after the start (a window that starts just after a roll: the frames of the roll itself put the
    start 2-3 cm back along it, measured on a designed run; ``echinus calibrate --still-xy``)."""
    q, used = rest_attitude(log, w.start)
    t0 = w.start * log.tick
    lo = max(t0 - 0.3, t0 - used * log.tick) if still_xy else t0 - 0.3
    near = np.flatnonzero(np.isfinite(log.camera_time) & (log.camera_time > lo) & (log.camera_time <= t0))
    if still_xy and near.size == 0:
        near = np.flatnonzero(np.isfinite(log.camera_time) & (log.camera_time > t0) & (log.camera_time <= t0 + 0.1))
    if near.size == 0:
        before = np.flatnonzero(np.isfinite(log.camera_time) & (log.camera_time <= t0))
        near = before[-1:] if before.size else np.flatnonzero(np.isfinite(log.camera_time))[:1]
    return q, np.mean(log.camera[near], axis=0)


def integrate_legs(log: RunLog, gains: NDArray[np.float64], at: list[int]) -> NDArray[np.float64]:
    """Leg lengths [m] at the starts of ticks ``at`` for each row of ``gains`` (C, N): the legs start
    retracted (or at ``log.leg_start`` where that is known) and move at gain x command, stopping at the
    stroke ends (bang-bang commands make the estimate exact whenever a leg has reached an end). Returns
    (C, len(at), N)."""
    from echinus import _core

    g = np.ascontiguousarray(np.atleast_2d(np.asarray(gains, dtype=np.float64)))
    lo, hi = log.robot.leg_length_min, log.robot.leg_length_max
    L = np.full(g.shape, lo)
    if log.leg_start is not None:
        L[:] = np.where(np.isfinite(log.leg_start), log.leg_start, lo)
    # compiled (actuator.hpp integrate_commanded): per tick, L = clip(L + gain x command x tick, lo, hi)
    return np.asarray(_core.integrate_legs(L, g, np.ascontiguousarray(log.commands, dtype=np.float64),
                                           float(log.tick), float(lo), float(hi), [int(k) for k in at]))


__all__ = ["RunLog", "Window", "choose_windows", "integrate_legs", "load_run", "measured_start", "push_onsets",
           "rest_attitude"]
