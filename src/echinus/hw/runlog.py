"""A bridged robot run as a run folder: the same trajectory.csv + summary.json that ``echinus run`` writes
and ``echinus calibrate`` reads (docs/calibration.md, docs/formats.md "Robot run folders").

What the host has of a real robot run (``echinus.hw.bridge.BridgeResult``): the robot's TELEMETRY frames
(robot clock ``time_ms``; the attitude the gait law used; the applied PWM duty of every leg), each
stamped with the host clock when it was read, and the position samples (the source's own timestamp,
x, y), each stamped with the host clock when it arrived. ``robot_log`` turns them into the columns
calibrate needs, on the robot's clock:

- rows: a uniform grid of the law's period (LAW_TICK = 10 ms at the 100 Hz IMU): the telemetry period P
  (the median spacing of ``time_ms``: 10 ms for the firmware of protocol 5, 20 ms before) divided by
  round(P / LAW_TICK) (at least 1); row k
  is tick k, t[k] its end [s] (t[0] = one tick). ``imu_quat``: the attitude of the newest frame at or
  before the tick's start. ``cmd`` [m/s] = duty x the robot's full-duty leg speed, of the newest frame
  at or before the tick's start + P/2: a duty first reported at a frame was set somewhere in the period
  before it, so it is taken to hold from half a period earlier (measured in SIL: the legs integrated
  from the log match the true ones best with no time shift, 0.63 mm RMS; taken from the frame's own
  time they matched best shifted by 10 ms).
  A row whose newest frame is more than ``MAX_HOLD`` periods old, or reports IMU_SILENT, has no
  attitude (nan), so no calibration window is placed over it; the command is held across the gap.
- clocks: robot -> host and source -> host are each a straight line through the lower envelope of
  (host stamp - remote time), i.e. the least-delayed samples (``clock_line``): an offset and a drift of
  the two clocks (an Arduino's ceramic resonator drifts by up to ~0.5 %).
- camera: each position sample's capture time, on the robot clock, is its source timestamp mapped to
  the host, minus ``camera_latency`` [s] (the source's own delay from capture to sending, which no
  clock fit can see: give it), mapped to the robot clock; ``camera_t`` [s] in the log. It is placed in
  the first row whose tick starts after it arrived (the next free row if two arrive in one tick).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.hw import wire as P
from echinus.model.robot import RobotSpec
from echinus.util import validation as v

MAX_HOLD = 3  # [ticks] a telemetry gap up to this long is bridged by holding the last frame's attitude


LAW_TICK = 0.01  # [s] the firmware's law period at the 100 Hz IMU: the log's tick (a divisor of the telemetry's)


CLOCK_CHUNK = 5.0  # [s] the lower envelope takes one minimum per chunk of this length


def clock_line(remote: NDArray[np.float64], local: NDArray[np.float64]) -> tuple[float, float]:
    """(a, b) with local = remote + a + b remote + delay, delay >= 0: a line (least squares) through the
    least-delayed sample of each CLOCK_CHUNK-second chunk of remote time, picked relative to the line so
    far (three rounds: a drift tilts a chunk by more than the delays spread), then lowered below every
    sample; the overall minimum (b = 0) for runs under two chunks. The least-delayed samples carry the
    clocks' relation; their own delay (unknown) is an error of the offset."""
    r, d = np.asarray(remote, dtype=np.float64), np.asarray(local, dtype=np.float64) - np.asarray(remote)
    if len(r) == 0:
        raise v.ConfigError("no samples to relate the clocks with")
    span = float(r.max() - r.min())
    if span < 2 * CLOCK_CHUNK:
        return float(d.min()), 0.0
    edges = np.arange(r.min(), r.max() + CLOCK_CHUNK, CLOCK_CHUNK)
    chunk = np.clip(np.searchsorted(edges, r, side="right") - 1, 0, len(edges) - 2)
    a, b = 0.0, 0.0
    for _ in range(3):  # the least delay per chunk, relative to the drift found so far (it tilts the chunk)
        rest = d - (a + b * r)
        pick = [int(np.flatnonzero(chunk == c)[np.argmin(rest[chunk == c])]) for c in np.unique(chunk)]
        b, a = (float(x) for x in np.polyfit(r[pick], d[pick], 1))
    # the line must stay below every sample (no negative delay): lower it by the worst violation
    a -= max(0.0, float(np.max(a + b * r - d)))
    return float(a), float(b)


def telemetry_tx_time(baud: int) -> float:
    """[s] a TELEMETRY frame's time on the wire (8N1: 10 bits a byte), the least delay from its time_ms
    to its last byte at the host, taken off the host stamps before the clock fit."""
    return (P.TELEMETRY_LEN_BASE + 7) * 10.0 / float(baud)


def robot_log(telemetry: list[dict[str, Any]], positions: NDArray[np.float64], spec: RobotSpec,
              camera_latency: float = 0.0, telemetry_delay: float = 0.0
              ) -> tuple[dict[str, NDArray[np.float64]], dict[str, Any]]:
    """The trajectory columns (t, cmd, imu_quat, camera, camera_t, heading, leg_est) of a bridged run and
    what was done to make them (``info``: tick, frames, held rows, rows without attitude, clock fits).

    telemetry: dicts of ``Telemetry.to_dict`` with ``host_time`` [s]; positions: (P, 4) rows (host
    arrival time, source time, x, y) [s, s, m, m]; telemetry_delay [s]: the known least delay of a frame
    (``telemetry_tx_time``), taken off its host stamp. Raises ConfigError when there is nothing to log."""
    tel = [t for t in telemetry if "host_time" in t and "time_ms" in t]
    if len(tel) < 3:
        raise v.ConfigError(f"the robot sent {len(tel)} telemetry frames; a run log needs at least 3")
    tau = np.array([t["time_ms"] for t in tel], dtype=np.float64) * 1e-3
    # frames not after every earlier one are dropped: repeats, and all after a robot reset (time_ms restarts)
    keep = np.concatenate([[True], tau[1:] > np.maximum.accumulate(tau)[:-1]])
    dropped = int(np.count_nonzero(~keep))
    tel = [t for t, k in zip(tel, keep, strict=True) if k]
    tau = tau[keep]
    host = np.array([t["host_time"] for t in tel], dtype=np.float64) - telemetry_delay
    tick = round(float(np.median(np.diff(tau))), 3)
    if not tick > 0:
        raise v.ConfigError(f"telemetry time_ms does not advance (median spacing {tick:g} s)")
    n = len(spec.leg_directions)
    duty = np.array([t["duty"] for t in tel], dtype=np.float64)
    if duty.shape[1] < n:
        raise v.ConfigError(f"telemetry carries {duty.shape[1]} legs' duty; the robot has {n} legs")
    att = np.array([t["attitude"] for t in tel], dtype=np.float64)
    silent = np.array(["imu_silent" in t.get("faults", ()) for t in tel])
    h = tick / max(1, round(tick / LAW_TICK))  # the log's tick
    rows = int(math.floor((tau[-1] - tau[0]) / h + 1e-9)) + 1
    start = tau[0] + h * np.arange(rows)  # log tick k starts here (robot clock)
    idx = np.searchsorted(tau, start + 1e-6, side="right") - 1  # the newest frame at the tick's start
    # a duty first reported at tau_j was set at some time in (tau_j - tick, tau_j]: in effect from tau_j - tick/2
    idc = np.searchsorted(tau, start + 0.5 * tick + 1e-6, side="right") - 1
    age = (start - tau[idx]) / tick
    att_rows = att[idx] / np.linalg.norm(att[idx], axis=1, keepdims=True)
    stale = (age > MAX_HOLD + 1e-6) | silent[idx]
    att_rows[stale] = np.nan
    ext = np.array([[np.nan if x is None else x for x in t.get("leg_extension_m", [None] * n)][:n] for t in tel],
                   dtype=np.float64)
    a_r, b_r = clock_line(tau, host)  # host = tau + a_r + b_r tau + delay
    cam = np.full((rows, 2), np.nan)
    cam_t = np.full(rows, np.nan)
    placed = 0
    a_s = b_s = 0.0
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 4)
    if len(pos):
        a_s, b_s = clock_line(pos[:, 1], pos[:, 0])

        def to_robot(h: NDArray[np.float64]) -> NDArray[np.float64]:
            return np.asarray((h - a_r) / (1.0 + b_r))

        arrive = to_robot(pos[:, 0])
        capture = to_robot(pos[:, 1] + a_s + b_s * pos[:, 1] - camera_latency)
        k = np.ceil((arrive - tau[0]) / h - 1e-9).astype(np.int64)
        for i in np.argsort(arrive, kind="stable"):
            r = max(int(k[i]), 0)
            while r < rows and not np.isnan(cam[r, 0]):
                r += 1
            if r < rows:
                cam[r] = pos[i, 2:4]
                cam_t[r] = capture[i] - tau[0]
                placed += 1
    cols = {"t": h * (1.0 + np.arange(rows)), "cmd": duty[idc, :n] * spec.leg_speed, "imu_quat": att_rows,
            "camera": cam, "camera_t": cam_t,
            "heading": np.array([t.get("heading", np.nan) for t in tel], dtype=np.float64)[idx],
            "leg_est": ext[idx] + spec.leg_length_min}
    info = {"tick_s": h, "telemetry_period_s": tick, "rows": rows, "telemetry_frames": len(tel),
            "telemetry_dropped": dropped, "held_rows": int(np.count_nonzero(age > 1.0 + 1e-6)),
            "rows_without_attitude": int(np.count_nonzero(stale)),
            "camera_samples": len(pos), "camera_rows": placed, "camera_latency_s": float(camera_latency),
            "telemetry_delay_s": float(telemetry_delay),
            "robot_clock_start_s": float(tau[0]),
            "clock_robot_to_host": {"offset_s": a_r, "drift": b_r},
            "clock_source_to_host": {"offset_s": a_s, "drift": b_s}}
    return cols, info


UNITS = {"t": "s", "cmd": "m/s", "imu_quat": "-", "camera": "m", "camera_t": "s", "heading": "rad", "leg_est": "m"}


def write_robot_run(out: str | Path, result: Any, spec: RobotSpec, path: Any, gait: Any, camera_latency: float = 0.0,
                    baud: int = 115200, terrain: Any = None, contact: Any = None,
                    extra: dict[str, Any] | None = None, controller: str = "closed") -> list[Path]:
    """Write ``result`` (a BridgeResult) as a run folder: trajectory.csv (``robot_log``'s columns),
    summary.json (the outcome, the log's making, and ``config`` with the robot, terrain, contact, gait,
    path and dt that calibrate reads), telemetry.csv and positions.csv (the raw records, host clock);
    controller: "closed" (the firmware's law, run_robot) or "open" (a LEGS stream, hw.leg_stream.run_legs).
    Every file is written into a staging folder and moved in complete (util.files.staged_dir)."""
    from echinus.control.sensors import SensorConfig
    from echinus.model.contact import ContactParams
    from echinus.model.terrain import Terrain
    from echinus.sim.world import DEFAULT_DT
    from echinus.util import files
    from echinus.util.meta import __version__

    pos = np.column_stack([result.time, result.source_time, result.position]) if len(result.time) else np.zeros((0, 4))
    try:
        cols, info = robot_log(result.telemetry, pos, spec, camera_latency, telemetry_tx_time(baud))
        error = None
    except v.ConfigError as e:  # keep the raw records and say why there is no trajectory.csv
        cols, info, error = {}, {"error": str(e)}, e
    terrain = terrain if terrain is not None else Terrain.flat()
    contact = contact if contact is not None else ContactParams()
    sensors = SensorConfig(camera_latency=camera_latency)
    summary = {
        "echinus": __version__, "controller": controller, "plant": "robot", "outcome": result.outcome,
        "tracker_progress_m": result.progress, "path": path.name, "path_length_m": path.length,
        "frames_sent": result.frames_sent, "bad_frames": result.bad_frames, "gait_ack": result.gait_ack,
        "robot_log": info, **(extra or {}),
        "config": {"run": {"path": path.name, "controller": controller, "plant": "robot", "dt": DEFAULT_DT},
                   "path": {"name": path.name, "points": path.points.tolist(), "closed": path.closed},
                   "robot": spec.to_dict(), "terrain": terrain.to_dict(), "contact": contact.to_dict(),
                   "gait": gait.to_dict(), "sensors": sensors.to_dict()},
    }
    tel = result.telemetry
    n = spec.n_legs
    raw_t = {"host_time": [t.get("host_time", np.nan) for t in tel], "time_ms": [t["time_ms"] for t in tel],
             "mode": [P.MODE_NAMES_INV.get(t["mode"], -1) for t in tel],
             "imu_silent": [float("imu_silent" in t["faults"]) for t in tel],
             "attitude": [t["attitude"] for t in tel] or np.zeros((0, 4)),
             "heading": [t["heading"] for t in tel], "duty": [t["duty"][:n] for t in tel] or np.zeros((0, n))}
    raw_p = {"host_time": pos[:, 0], "source_time": pos[:, 1], "x": pos[:, 2], "y": pos[:, 3],
             "heading_sent": result.heading}
    d = Path(out)
    with files.staged_dir(d) as tmp:
        if error is None:
            files.write_csv(tmp / "trajectory.csv", cols, UNITS)
        files.write_json(tmp / "summary.json", summary)
        files.write_csv(tmp / "telemetry.csv", raw_t, {"host_time": "s", "time_ms": "ms", "heading": "rad"})
        files.write_csv(tmp / "positions.csv", raw_p, {"host_time": "s", "source_time": "s", "x": "m", "y": "m",
                                                       "heading_sent": "rad"})
    if error is not None:
        raise v.ConfigError(f"{d}: no trajectory.csv: {error} (the raw records are in telemetry.csv and "
                            "positions.csv)")
    return [d / "trajectory.csv", d / "summary.json", d / "telemetry.csv", d / "positions.csv"]


__all__ = ["MAX_HOLD", "clock_line", "robot_log", "telemetry_tx_time", "write_robot_run"]
