"""A run folder as a Rerun recording (docs/formats.md, "Rerun recordings"): ``echinus export RUN --rerun``
writes ``RUN/run.rrd``, which the Rerun viewer opens (``rerun RUN/run.rrd``), with the robot drawn in 3-D.

``rerun-sdk`` is the optional extra ``[viz]`` (a ~190 MB wheel: not in ``[test]``). One timeline, ``t``
(the row's time [s], as a duration; robot runs: the robot's clock from the log's start). Entities, where
the folder has the data:

| entity | archetype | what |
|---|---|---|
| world/path | LineStrips3D (static) | the tracked path on the ground |
| world/centre_path | LineStrips3D (static) | the centre's whole path |
| world/robot/centre | Points3D | the centre (robot: the camera's x, y at the rest height, held; else the origin) |
| world/robot/legs | LineStrips3D | each leg a segment from the centre along its direction R(q) d_n, its length l_n |
| world/robot/contacts | Points3D | the feet within CONTACT_EPS of the terrain (the simulator's true state) |
| world/camera | Points3D | each camera fix (x, y, 0) |
| events | TextLog | start, end (outcome), and for robot runs each mode or IMU change |
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from echinus.hw.mcap_log import CONTACT_EPS, columns, contacts, read_run_folder, robot_events
from echinus.util import files
from echinus.util import validation as v
from echinus.util.quat import quat_to_matrix

ENTITIES = ("world/path", "world/centre_path", "world/robot/centre", "world/robot/legs", "world/robot/contacts",
            "world/camera", "events")


def _held(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows with a NaN take the last finite row before them (NaN until the first)."""
    out = x.copy()
    for k in range(1, len(out)):
        if not np.all(np.isfinite(out[k])):
            out[k] = out[k - 1]
    return out


def write_rerun(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the run folder as a Rerun recording (default ``FOLDER/run.rrd``), atomically; returns its path."""
    try:
        import rerun as rr
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise v.ConfigError("Rerun recordings need rerun-sdk (a ~190 MB wheel): pip install 'echinus[viz]'") from e
    d = Path(folder)
    run = read_run_folder(d)
    summary, spec, terrain, names, data = run.summary, run.spec, run.terrain, run.names, run.data
    cfg = summary.get("config", {})
    n = spec.n_legs
    t = run.t
    pos, quat = columns(names, data, "pos", 3), columns(names, data, "quat", 4)
    true_legs = columns(names, data, "leg", n)
    legs = true_legs if true_legs is not None else columns(names, data, "leg_est", n)
    cam = columns(names, data, "camera", 2)
    if quat is None:  # a robot: the IMU's attitude
        imu = columns(names, data, "imu_quat", 4)
        quat = _held(imu) if imu is not None else None
    if pos is None and cam is not None and np.any(np.isfinite(cam)):  # a robot: the camera's x, y, held
        pos = _held(np.column_stack([cam, np.full(len(cam), spec.rest_height())]))
    elif pos is None:  # a robot without a position source: drawn where it stands, at the origin
        pos = np.tile([0.0, 0.0, spec.rest_height()], (len(t), 1))
    clear = contacts(spec, terrain, pos, quat, true_legs) if (
        pos is not None and quat is not None and true_legs is not None) else None
    dirs = np.asarray(spec.leg_directions, dtype=np.float64)
    events: list[tuple[float, str]] = [(0.0, f"start: {summary.get('controller', '?')} loop on "
                                             f"{summary.get('plant', '?')}")]
    events += [(tk, f"{m['kind']}: {m['detail']}") for _, tk, m in robot_events(d / "telemetry.csv", summary)]
    events.append((float(t[-1]) if len(t) else 0.0, f"end: {summary.get('outcome', '?')}"))
    dest = Path(out) if out is not None else d / "run.rrd"

    def write(path: str) -> None:
        rec = rr.RecordingStream("echinus", recording_id=str(summary.get("run_id", d.name)))
        rec.save(path)
        pts = (cfg.get("path") or {}).get("points")
        if pts:
            p = np.asarray(pts, dtype=np.float64)
            rec.log("world/path", rr.LineStrips3D([np.column_stack([p, np.zeros(len(p))])], colors=[[120, 120, 120]]),
                    static=True)
        if pos is not None:
            ok = np.all(np.isfinite(pos), axis=1)
            rec.log("world/centre_path", rr.LineStrips3D([pos[ok]], colors=[[40, 110, 220]]), static=True)
        for k, tk in enumerate(t.tolist()):
            rec.set_time("t", duration=tk)
            c = pos[k] if pos is not None else None
            have_c = c is not None and bool(np.all(np.isfinite(c)))
            if have_c:
                rec.log("world/robot/centre", rr.Points3D([c], radii=0.01, colors=[[40, 110, 220]]))
            if have_c and quat is not None and legs is not None and np.all(np.isfinite(quat[k])):
                lk = np.nan_to_num(legs[k], nan=spec.leg_length_min)
                feet = c + (quat_to_matrix(quat[k]) @ (dirs * lk[:, None]).T).T
                rec.log("world/robot/legs", rr.LineStrips3D([[c, f] for f in feet], colors=[[230, 120, 30]]))
                if clear is not None:
                    rec.log("world/robot/contacts", rr.Points3D(feet[clear[k] <= CONTACT_EPS], radii=0.012,
                                                                colors=[[220, 30, 30]]))
            if cam is not None and np.all(np.isfinite(cam[k])):
                rec.log("world/camera", rr.Points3D([[cam[k, 0], cam[k, 1], 0.0]], radii=0.006, colors=[[30, 160, 60]]))
        for tk, text in events:
            rec.set_time("t", duration=max(0.0, tk))
            rec.log("events", rr.TextLog(text))
        rec.flush()
        rec.disconnect()

    files.write_with(dest, write)
    return dest


__all__ = ["ENTITIES", "write_rerun"]
