"""A run folder as MCAP (docs/formats.md, "MCAP logs"): the file format of ROS 2 bags, which Foxglove opens.

Every run folder (``echinus run``, ``replay``, ``robot``) becomes one ``run.mcap``, JSON-encoded messages on
channels with JSON schemas (the ``mcap`` package, the optional extra ``[logs]``). Log time is the run's
time ``t`` [s] (robot runs: the robot's clock from the log's start), in ns. Channels, where the folder has
the data:

| topic | schema | from |
|---|---|---|
| /echinus/pose | foxglove.PoseInFrame (3-D panel) | the simulator's centre and attitude (pos_*, quat_*) |
| /echinus/attitude | echinus.Attitude | true attitude (quat_*) |
| /echinus/imu | echinus.Attitude | the IMU's reading (imu_quat_*) |
| /echinus/centre | echinus.Centre | true centre (pos_*) [m] |
| /echinus/legs | echinus.Legs | leg lengths (leg_* true; robot: leg_est estimated) [m] and commands (cmd_*) [m/s] |
| /echinus/contacts | echinus.Contacts | legs whose feet are within CONTACT_EPS of the terrain (from pos, quat, leg_*) |
| /echinus/camera | echinus.CameraFix | camera fixes (camera_*, capture time camera_t where recorded) |
| /echinus/heading | echinus.Heading | the commanded heading [rad] (closed loop) |
| /echinus/events | echinus.Event | start, end (outcome), and for robot runs each mode or fault change |
| /echinus/summary | echinus.Summary | summary.json, once, at the start |
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.util import files
from echinus.util import validation as v
from echinus.util.quat import quat_to_matrix

CONTACT_EPS = 1e-3  # [m] a foot this close to the terrain (or inside it) is in contact


def _num(kind: str = "number") -> dict[str, Any]:
    return {"type": kind}


def _obj(props: dict[str, Any], title: str) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props, "required": list(props)}


_ARRAY = {"type": "array", "items": {"type": ["number", "null"]}}
_QUAT = {"w": _num(), "x": _num(), "y": _num(), "z": _num()}
_TIME = _obj({"sec": _num("integer"), "nsec": _num("integer")}, "time")
SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _obj({"timestamp": _TIME, "frame_id": _num("string"), "pose": _obj({
        "position": _obj({"x": _num(), "y": _num(), "z": _num()}, "position"),
        "orientation": _obj({"x": _num(), "y": _num(), "z": _num(), "w": _num()}, "orientation")}, "pose")},
        "foxglove.PoseInFrame"),
    "echinus.Attitude": _obj({"t": _num(), **_QUAT}, "attitude (w, x, y, z), body -> world"),
    "echinus.Centre": _obj({"t": _num(), "x": _num(), "y": _num(), "z": _num()}, "centre [m]"),
    "echinus.Legs": _obj({"t": _num(), "lengths": _ARRAY, "commands": _ARRAY}, "leg lengths [m], commands [m/s]"),
    "echinus.Contacts": _obj({"t": _num(), "legs": {"type": "array", "items": {"type": "integer"}},
                              "foot_clearance": _ARRAY}, "legs in contact; foot clearance [m]"),
    "echinus.CameraFix": _obj({"t": _num(), "x": _num(), "y": _num(), "capture_t": {"type": ["number", "null"]}},
                              "camera fix [m]"),
    "echinus.Heading": _obj({"t": _num(), "heading": _num()}, "commanded heading [rad]"),
    "echinus.Event": _obj({"t": _num(), "kind": _num("string"), "detail": _num("string")}, "event"),
    "echinus.Summary": {"title": "summary.json", "type": "object"},
}


TOPICS = {"/echinus/pose": "foxglove.PoseInFrame", "/echinus/attitude": "echinus.Attitude",
          "/echinus/imu": "echinus.Attitude", "/echinus/centre": "echinus.Centre", "/echinus/legs": "echinus.Legs",
          "/echinus/contacts": "echinus.Contacts", "/echinus/camera": "echinus.CameraFix",
          "/echinus/heading": "echinus.Heading", "/echinus/events": "echinus.Event",
          "/echinus/summary": "echinus.Summary"}


def columns(names: list[str], data: NDArray[np.float64], prefix: str, n: int) -> NDArray[np.float64] | None:
    """Columns prefix_0 .. prefix_{n-1} of a trajectory.csv as a (T, n) array, or None if any is missing."""
    keys = [f"{prefix}_{i}" for i in range(n)]
    if not all(k in names for k in keys):
        return None
    return np.asarray(data[:, [names.index(k) for k in keys]], dtype=np.float64)


@dataclass(frozen=True)
class RunFolder:
    """A run folder as `echinus run`, `replay` and `robot` write it: its summary, robot, terrain and the
    trajectory.csv columns (names, data; ``t`` checked)."""

    summary: dict[str, Any]
    spec: RobotSpec
    terrain: Terrain
    names: list[str]
    data: NDArray[np.float64]

    @property
    def t(self) -> NDArray[np.float64]:
        return np.asarray(self.data[:, self.names.index("t")], dtype=np.float64)

    def columns(self, prefix: str, n: int) -> NDArray[np.float64] | None:
        return columns(self.names, self.data, prefix, n)


def read_run_folder(folder: str | Path) -> RunFolder:
    """Read a run folder (trajectory.csv + summary.json), with a clear error if it is not one."""
    d = Path(folder)
    csv, js = d / "trajectory.csv", d / "summary.json"
    if not csv.is_file() or not js.is_file():
        raise v.ConfigError(f"{d}: not a run folder (trajectory.csv and summary.json are written by "
                            "`echinus run`, `replay` and `robot`)")
    summary = json.loads(js.read_text(encoding="utf-8"))
    cfg = summary.get("config", {})
    spec = RobotSpec.from_dict(cfg["robot"], str(js)) if "robot" in cfg else RobotSpec.paper12()
    terrain = Terrain.from_dict(cfg["terrain"], str(js)) if "terrain" in cfg else Terrain.flat()
    names, data = files.read_csv(csv)
    if "t" not in names:
        raise v.ConfigError(f"{csv}: column 't' is missing")
    return RunFolder(summary, spec, terrain, names, data)


def _fin(x: Any) -> float | None:
    return float(x) if math.isfinite(float(x)) else None


def contacts(spec: RobotSpec, terrain: Terrain, pos: NDArray[np.float64], quat: NDArray[np.float64],
             legs: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, N) foot clearance [m] above the terrain: the signed distance of each foot sphere (centre + R(q)
    d (L - r_s), radius r_s; docs/model.md) less its radius; <= 0 where the contact model has it pressed in."""
    out = np.empty(legs.shape)
    for k in range(len(pos)):
        feet = pos[k] + (quat_to_matrix(quat[k]) @ spec.foot_centres(legs[k]).T).T
        out[k] = terrain.signed_distance(feet)[0] - spec.foot_radius
    return out


def _messages(folder: Path) -> tuple[list[tuple[str, float, dict[str, Any]]], dict[str, Any]]:
    """(topic, t [s], message) of a run folder, and its summary."""
    run = read_run_folder(folder)
    summary, spec, terrain, names, data = run.summary, run.spec, run.terrain, run.names, run.data
    n = spec.n_legs
    t = run.t
    pos, quat, imu = run.columns("pos", 3), run.columns("quat", 4), run.columns("imu_quat", 4)
    legs = columns(names, data, "leg", n)
    legs = legs if legs is not None else columns(names, data, "leg_est", n)
    cmd, cam = columns(names, data, "cmd", n), columns(names, data, "camera", 2)
    cam_t = data[:, names.index("camera_t")] if "camera_t" in names else None
    head = data[:, names.index("heading")] if "heading" in names else None
    out: list[tuple[str, float, dict[str, Any]]] = [
        ("/echinus/summary", 0.0, summary),
        ("/echinus/events", 0.0, {"t": 0.0, "kind": "start", "detail": f"{summary.get('controller', '?')} loop on "
                                                                        f"{summary.get('plant', '?')}"})]
    true_legs = columns(names, data, "leg", n)  # the simulator's (a robot's leg_est is no contact evidence)
    clear = contacts(spec, terrain, pos, quat, true_legs) if (
        pos is not None and quat is not None and true_legs is not None) else None
    for k, tk in enumerate(t.tolist()):
        if pos is not None and quat is not None:
            sec = int(math.floor(tk))
            out.append(("/echinus/pose", tk, {"timestamp": {"sec": sec, "nsec": int(round((tk - sec) * 1e9))},
                                               "frame_id": "world", "pose": {
                "position": dict(zip("xyz", pos[k].tolist(), strict=True)),
                "orientation": dict(zip("xyzw", [*quat[k, 1:].tolist(), float(quat[k, 0])], strict=True))}}))
            out.append(("/echinus/attitude", tk, {"t": tk, **dict(zip("wxyz", quat[k].tolist(), strict=True))}))
            out.append(("/echinus/centre", tk, {"t": tk, **dict(zip("xyz", pos[k].tolist(), strict=True))}))
        if imu is not None and np.all(np.isfinite(imu[k])):
            out.append(("/echinus/imu", tk, {"t": tk, **dict(zip("wxyz", imu[k].tolist(), strict=True))}))
        if legs is not None or cmd is not None:
            out.append(("/echinus/legs", tk, {"t": tk, "lengths": [] if legs is None else [_fin(x) for x in legs[k]],
                                               "commands": [] if cmd is None else [_fin(x) for x in cmd[k]]}))
        if clear is not None:
            out.append(("/echinus/contacts", tk, {"t": tk, "legs": np.flatnonzero(clear[k] <= CONTACT_EPS).tolist(),
                                                   "foot_clearance": clear[k].tolist()}))
        if cam is not None and np.all(np.isfinite(cam[k])):
            out.append(("/echinus/camera", tk, {"t": tk, "x": float(cam[k, 0]), "y": float(cam[k, 1]),
                                                 "capture_t": None if cam_t is None else _fin(cam_t[k])}))
        if head is not None and math.isfinite(head[k]):
            out.append(("/echinus/heading", tk, {"t": tk, "heading": float(head[k])}))
    out += robot_events(folder / "telemetry.csv", summary)
    t_end = float(t[-1]) if len(t) else 0.0
    out.append(("/echinus/events", t_end, {"t": t_end, "kind": "end", "detail": str(summary.get("outcome", "?"))}))
    return out, summary


def robot_events(tel_csv: Path, summary: dict[str, Any]) -> list[tuple[str, float, dict[str, Any]]]:
    """A robot run's mode and IMU changes (telemetry.csv), on the log's clock (robot_log's start)."""
    if not tel_csv.is_file():
        return []
    from echinus.hw import wire as P

    names, data = files.read_csv(tel_csv)
    if not len(data) or "time_ms" not in names:
        return []
    t0 = float(summary.get("robot_log", {}).get("robot_clock_start_s", data[0, names.index("time_ms")] * 1e-3))
    out = []
    last: tuple[int, int] | None = None
    for row in data:
        mode, silent = int(row[names.index("mode")]), int(row[names.index("imu_silent")])
        if (mode, silent) != last:
            tk = float(row[names.index("time_ms")]) * 1e-3 - t0
            out.append(("/echinus/events", tk, {"t": tk, "kind": "mode", "detail": P.MODE_NAMES.get(mode, str(mode))
                                                + (", imu_silent" if silent else "")}))
            last = (mode, silent)
    return out


def write_mcap(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the run folder as MCAP (default ``FOLDER/run.mcap``), atomically; returns its path."""
    try:
        from mcap.writer import Writer
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise v.ConfigError("MCAP logs need the mcap package: pip install 'echinus[logs]'") from e
    d = Path(folder)
    msgs, _ = _messages(d)
    dest = Path(out) if out is not None else d / "run.mcap"
    msgs.sort(key=lambda m: m[1])  # log time order (stable: a tick's channels stay together)
    with files.atomic_open(dest, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="echinus")
        sids = {name: w.register_schema(name=name, encoding="jsonschema", data=json.dumps(s).encode())
                for name, s in SCHEMAS.items()}
        cids = {topic: w.register_channel(topic=topic, message_encoding="json", schema_id=sids[schema])
                for topic, schema in TOPICS.items()}
        for seq, (topic, tk, m) in enumerate(msgs):
            ns = max(0, int(round(tk * 1e9)))
            w.add_message(channel_id=cids[topic], log_time=ns, publish_time=ns, sequence=seq,
                          data=json.dumps(m, allow_nan=False).encode())
        w.finish()
    return dest


def read_mcap(path: str | Path, out: str | Path) -> Path:
    """The run folder of an MCAP file written by ``write_mcap``, made again in ``out`` (trajectory.csv with
    the columns ``echinus calibrate`` reads: t, cmd, imu_quat, camera, camera_t, leg_est / leg; and
    summary.json), so that calibrate reads an MCAP log as it reads the folder; returns ``out``. JSON
    carries every float exactly (shortest repr), so the columns are the folder's bit for bit."""
    try:
        from mcap.reader import make_reader
    except ImportError as e:  # pragma: no cover - depends on the machine
        raise v.ConfigError("MCAP logs need the mcap package: pip install 'echinus[logs]'") from e
    p = Path(path)
    by: dict[str, list[dict[str, Any]]] = {}
    try:
        with open(p, "rb") as f:
            for _s, ch, msg in make_reader(f).iter_messages():
                by.setdefault(ch.topic, []).append(json.loads(msg.data))
    except Exception as e:  # mcap raises its own errors on a truncated or foreign file
        raise v.ConfigError(f"{p}: not an MCAP file of an echinus run ({e})") from None
    if not by.get("/echinus/summary") or not by.get("/echinus/legs"):
        raise v.ConfigError(f"{p}: no /echinus/summary or /echinus/legs channel (not written by echinus export)")
    summary = by["/echinus/summary"][0]
    legs = by["/echinus/legs"]
    t = np.array([m["t"] for m in legs], dtype=np.float64)
    row = {tk: k for k, tk in enumerate(t.tolist())}

    def nan_col(width: int) -> NDArray[np.float64]:
        return np.full((len(t), width), np.nan)

    imu, cam, cam_t = nan_col(4), nan_col(2), nan_col(1)
    for m in by.get("/echinus/imu", []):
        imu[row[m["t"]]] = [m["w"], m["x"], m["y"], m["z"]]
    for m in by.get("/echinus/camera", []):
        cam[row[m["t"]]] = [m["x"], m["y"]]
        cam_t[row[m["t"]], 0] = np.nan if m["capture_t"] is None else m["capture_t"]

    def arr(key: str) -> NDArray[np.float64]:
        return np.array([[np.nan if x is None else x for x in m[key]] for m in legs], dtype=np.float64)

    robot = summary.get("plant") == "robot"
    cols: dict[str, Any] = {"t": t, "cmd": arr("commands"), "imu_quat": imu, "camera": cam}
    if robot:
        cols.update({"camera_t": cam_t[:, 0], "leg_est": arr("lengths")})
    else:
        cols["leg"] = arr("lengths")
    d = Path(out)
    with files.staged_dir(d) as tmp:
        files.write_csv(tmp / "trajectory.csv", cols, {"t": "s", "cmd": "m/s", "camera": "m", "camera_t": "s",
                                                       "leg_est": "m", "leg": "m"})
        files.write_json(tmp / "summary.json", summary)
    return d


__all__ = ["CONTACT_EPS", "SCHEMAS", "TOPICS", "contacts", "read_mcap", "robot_events", "write_mcap"]
