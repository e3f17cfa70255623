"""Run folders as Rerun recordings (issue 25; hw.rerun_log, ``echinus export RUN --rerun``): written for a
closed-loop run and read back with rerun's own reader (rerun.chunk.RrdReader): every entity, one row per
trajectory row on the timeline ``t``, the legs drawn from the centre along their directions with the
folder's lengths. rerun-sdk is a ~190 MB wheel (the extra ``[viz]``, not ``[test]``): skips without it."""

from __future__ import annotations

import pathlib

import numpy as np
import pyarrow as pa
import pytest

rrd = pytest.importorskip("rerun.chunk", reason="rerun-sdk is not installed (pip install 'echinus[viz]', ~190 MB)")

from echinus.cli import main  # noqa: E402
from echinus.model.robot import RobotSpec  # noqa: E402
from echinus.util.files import read_csv  # noqa: E402
from echinus.util.quat import quat_to_matrix  # noqa: E402


def _read(path: pathlib.Path) -> dict[str, dict[str, list]]:
    """{entity: {column: values}} of every chunk, in row order of the timeline t (rerun's own reader)."""
    out: dict[str, dict[str, list]] = {}
    for chunk in rrd.RrdReader(path).stream():
        cols = out.setdefault(chunk.entity_path, {})
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name == "t":  # the timeline [ns]
                cols.setdefault(name, []).extend(rb.column(name).cast(pa.int64()).to_pylist())
            elif ":" in name:  # Archetype:component data columns (not the row ids and log_time)
                cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    for cols in out.values():
        if "t" in cols:
            order = np.argsort(cols["t"], kind="stable")
            for name in cols:
                cols[name] = [cols[name][i] for i in order]
    return out


def test_closed_loop_run_as_rerun(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--timeout", "3", "--out", str(out), "--no-html",
                 "--quiet"]) == 0
    assert main(["export", str(out), "--rerun"]) == 0
    got = _read(out / "run.rrd")
    names, data = read_csv(out / "trajectory.csv")
    t = data[:, names.index("t")]
    for e in ("/world/robot/centre", "/world/robot/legs", "/world/robot/contacts"):
        assert len(got[e]["t"]) == len(t), e
    for e in ("/world/path", "/world/centre_path"):  # static: one row, no timeline
        assert len(got[e]["LineStrips3D:strips"]) == 1 and "t" not in got[e]
    cams = np.isfinite(data[:, names.index("camera_0")])
    assert len(got["/world/camera"]["t"]) == int(np.count_nonzero(cams)) > 0
    ev = [x[0] for x in got["/events"]["TextLog:text"]]  # one text a row
    assert len(ev) == 2 and ev[0].startswith("start: closed loop") and ev[1].startswith("end: ")
    np.testing.assert_array_equal(got["/world/robot/legs"]["t"], np.round(t * 1e9).astype(np.int64))
    # the legs: 12 segments from the centre along R(q) d_n, l_n long (float32 in the recording)
    spec = RobotSpec.paper12()
    pos = data[:, [names.index(f"pos_{i}") for i in range(3)]]
    quat = data[:, [names.index(f"quat_{i}") for i in range(4)]]
    legs = data[:, [names.index(f"leg_{i}") for i in range(12)]]
    for k in (0, len(t) // 2, len(t) - 1):
        strips = np.array(got["/world/robot/legs"]["LineStrips3D:strips"][k])
        assert strips.shape == (12, 2, 3)
        np.testing.assert_allclose(strips[:, 0], np.repeat(pos[k][None], 12, axis=0), atol=1e-6)
        feet = pos[k] + (quat_to_matrix(quat[k]) @ (np.asarray(spec.leg_directions) * legs[k][:, None]).T).T
        np.testing.assert_allclose(strips[:, 1], feet, atol=1e-6)
        np.testing.assert_allclose(np.linalg.norm(strips[:, 1] - strips[:, 0], axis=1), legs[k], atol=1e-6)
        centre = got["/world/robot/centre"]["Points3D:positions"][k]
        np.testing.assert_allclose(centre, [pos[k]], atol=1e-6)
    # contacts on flat ground: always some feet, each at a leg's end, pressed at most 1 cm in
    for k in range(0, len(t), 50):
        c = np.array(got["/world/robot/contacts"]["Points3D:positions"][k])
        assert len(c) >= 1 and np.all(c[:, 2] < spec.foot_radius + 2e-3)


def test_robot_run_folder_as_rerun(tmp_path: pathlib.Path) -> None:
    """A robot's folder (no true state): the legs drawn from the IMU's attitude and the firmware's length
    estimates, no contacts, every change of mode an event."""
    from echinus.control.gait import GaitParams
    from echinus.control.routes import Route
    from echinus.hw import bridge, runlog

    n = 300
    tau = 0.5 + 0.01 * np.arange(n)
    tel = [{"time_ms": int(round(tau[j] * 1000)), "host_time": float(tau[j] + 2.0), "attitude": [1.0, 0, 0, 0],
            "duty": [1.0 if j < 200 else 0.0] * 12, "heading": 0.1, "mode": "legs" if j < 200 else "idle",
            "leg_extension_m": [0.02] * 12, "faults": [] if j < 200 else ["legs_silent"]} for j in range(n)]
    res = bridge.BridgeResult(np.zeros(0), np.zeros((0, 2)), np.zeros(0), tel, "done", 0.0, None, n, 0)
    runlog.write_robot_run(tmp_path / "r", res, RobotSpec.paper12(), Route.line(1.0), GaitParams(), controller="open")
    names, data = read_csv(tmp_path / "r" / "trajectory.csv")
    assert main(["export", str(tmp_path / "r"), "--rerun"]) == 0
    got = _read(tmp_path / "r" / "run.rrd")
    assert "/world/robot/contacts" not in got and "/world/camera" not in got
    assert len(got["/world/robot/legs"]["t"]) == len(data)
    est = data[:, [names.index(f"leg_est_{i}") for i in range(12)]]
    strips = np.array(got["/world/robot/legs"]["LineStrips3D:strips"][-1])
    np.testing.assert_allclose(np.linalg.norm(strips[:, 1] - strips[:, 0], axis=1), est[-1], atol=1e-6)
    ev = [x[0] for x in got["/events"]["TextLog:text"]]
    assert [e for e in ev if e.startswith("mode")] == ["mode: legs", "mode: idle"] and ev[-1] == "end: done"


def test_export_rerun_refuses(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path), "--rerun"]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["export", str(tmp_path), "--rerun", "--mcap", "--out", str(tmp_path / "x")]) == 2
    assert "--out names one file" in capsys.readouterr().err
