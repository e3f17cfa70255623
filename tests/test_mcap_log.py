"""Run folders as MCAP (issue 25; hw.mcap_log, ``echinus export RUN --mcap``): written for a closed-loop
run, an open-loop replay and a robot run folder, and read back with the mcap package's own reader: the
schemas, the channels, one message per row and the values of the CSV, contacts true to the geometry."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

mcap_reader = pytest.importorskip("mcap.reader", reason="the mcap package (pip install 'echinus[logs]')")

from echinus.cli import main  # noqa: E402
from echinus.util.files import read_csv  # noqa: E402


def _read(path: pathlib.Path) -> tuple[dict[str, str], dict[str, list[tuple[int, dict]]]]:
    """{topic: schema name} and {topic: [(log_time ns, message)]}, by mcap's reader."""
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        for s in summary.schemas.values():
            assert s.encoding == "jsonschema" and json.loads(s.data)["type"] == "object"
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        msgs: dict[str, list[tuple[int, dict]]] = {}
        last = -1
        for _schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json" and message.log_time >= last  # time order
            last = message.log_time
            msgs.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return topics, msgs


def _cols(names: list[str], data: np.ndarray, prefix: str, n: int) -> np.ndarray:
    return data[:, [names.index(f"{prefix}_{i}") for i in range(n)]]


def test_closed_loop_run_as_mcap(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "run"
    assert main(["run", "--path", "line", "--plant", "nominal", "--timeout", "7", "--out", str(out), "--no-html",
                 "--quiet"]) == 0
    assert main(["export", str(out), "--mcap"]) == 0
    topics, msgs = _read(out / "run.mcap")
    assert topics["/echinus/pose"] == "foxglove.PoseInFrame" and topics["/echinus/legs"] == "echinus.Legs"
    names, data = read_csv(out / "trajectory.csv")
    t = data[:, names.index("t")]
    for topic in ("/echinus/pose", "/echinus/attitude", "/echinus/centre", "/echinus/legs", "/echinus/contacts",
                  "/echinus/imu", "/echinus/heading"):
        assert len(msgs[topic]) == len(t), topic
    np.testing.assert_array_equal([ns for ns, _ in msgs["/echinus/centre"]], np.round(t * 1e9).astype(np.int64))
    np.testing.assert_array_equal([[m["x"], m["y"], m["z"]] for _, m in msgs["/echinus/centre"]],
                                  _cols(names, data, "pos", 3))
    np.testing.assert_array_equal([m["lengths"] for _, m in msgs["/echinus/legs"]], _cols(names, data, "leg", 12))
    np.testing.assert_array_equal([m["commands"] for _, m in msgs["/echinus/legs"]], _cols(names, data, "cmd", 12))
    q = _cols(names, data, "quat", 4)
    p0 = msgs["/echinus/pose"][0][1]["pose"]["orientation"]
    assert [p0["w"], p0["x"], p0["y"], p0["z"]] == q[0].tolist()
    # contacts: on flat ground the robot always stands on some feet, pressed a little into the floor (the
    # penalty contact), and the legs listed are exactly those within CONTACT_EPS
    for _, m in msgs["/echinus/contacts"]:
        clear = np.array(m["foot_clearance"])
        assert len(m["legs"]) >= 1 and -0.01 < clear.min() <= 1e-3
        assert set(m["legs"]) == set(np.flatnonzero(clear <= 1e-3).tolist())
    cams = np.isfinite(data[:, names.index("camera_0")])
    assert len(msgs["/echinus/camera"]) == int(np.count_nonzero(cams)) > 0
    ev = [m for _, m in msgs["/echinus/events"]]
    assert ev[0]["kind"] == "start" and ev[-1]["kind"] == "end"
    assert msgs["/echinus/summary"][0][1]["controller"] == "closed"
    # calibrate reads the MCAP as it reads the folder: the same log, bit for bit
    from echinus.calibration.logs import load_run

    a, b = load_run(out), load_run(out / "run.mcap")
    assert a.tick == b.tick and a.dt == b.dt and a.robot.to_dict() == b.robot.to_dict()
    for x, y in ((a.commands, b.commands), (a.imu, b.imu), (a.camera, b.camera), (a.camera_time, b.camera_time)):
        np.testing.assert_array_equal(x, y)
    assert main(["calibrate", str(out / "run.mcap"), "--out", str(tmp_path / "fit"), "--windows", "2",
                 "--window", "1.0", "--iterations", "1", "--quiet"]) == 0


def test_open_loop_replay_as_mcap(tmp_path: pathlib.Path) -> None:
    assert main(["gait", "--path", "line", "--timeout", "2", "--out", str(tmp_path / "g"), "--quiet"]) == 0
    out = tmp_path / "rep"
    assert main(["replay", str(tmp_path / "g" / "gait.csv"), "--plant", "nominal", "--out", str(out), "--no-html",
                 "--quiet", "--mcap"]) == 0  # written with the folder
    assert main(["export", str(out), "--mcap", "--out", str(tmp_path / "x.mcap")]) == 0
    assert (tmp_path / "x.mcap").read_bytes() == (out / "run.mcap").read_bytes()  # deterministic
    _, msgs = _read(tmp_path / "x.mcap")
    assert "/echinus/imu" not in msgs and "/echinus/camera" not in msgs  # open loop: no sensors
    assert len(msgs["/echinus/pose"]) == 200 and msgs["/echinus/summary"][0][1]["controller"] == "open"


def test_robot_run_folder_as_mcap(tmp_path: pathlib.Path) -> None:
    from echinus.control.gait import GaitParams
    from echinus.control.routes import Route
    from echinus.hw import bridge, runlog
    from echinus.model.robot import RobotSpec

    n = 400
    tau = 0.5 + 0.01 * np.arange(n)  # 100 Hz telemetry, a robot clock starting at 0.5 s
    tel = [{"time_ms": int(round(tau[j] * 1000)), "host_time": float(tau[j] + 2.0), "attitude": [1.0, 0, 0, 0],
            "duty": [1.0 if j < 200 else 0.0] * 12, "heading": 0.1, "mode": "legs" if j < 300 else "idle",
            "leg_extension_m": [0.01] * 12, "faults": [] if j < 300 else ["legs_silent"]} for j in range(n)]
    res = bridge.BridgeResult(np.zeros(0), np.zeros((0, 2)), np.zeros(0), tel, "done", 0.0, None, n, 0)
    runlog.write_robot_run(tmp_path / "r", res, RobotSpec.paper12(), Route.line(1.0), GaitParams(),
                           controller="open")
    runlog_names, data = read_csv(tmp_path / "r" / "trajectory.csv")
    assert main(["export", str(tmp_path / "r"), "--mcap"]) == 0
    _, msgs = _read(tmp_path / "r" / "run.mcap")
    assert "/echinus/pose" not in msgs and "/echinus/contacts" not in msgs  # a robot has no true state
    assert len(msgs["/echinus/imu"]) == len(data) == len(msgs["/echinus/legs"])
    np.testing.assert_array_equal([m["lengths"] for _, m in msgs["/echinus/legs"]],
                                  _cols(runlog_names, data, "leg_est", 12))
    modes = [m["detail"] for _, m in msgs["/echinus/events"] if m["kind"] == "mode"]
    assert modes == ["legs", "idle"]
    t_idle = [m["t"] for _, m in msgs["/echinus/events"] if m["kind"] == "mode"][1]
    assert t_idle == pytest.approx(3.0, abs=1e-9)  # frame 300 is 3 s after the log's start


def test_robot_mcap_reads_back_as_the_folder(tmp_path: pathlib.Path) -> None:
    """A robot folder's columns (leg_est, camera_t) come back from its MCAP unchanged."""
    from echinus.control.gait import GaitParams
    from echinus.control.routes import Route
    from echinus.hw import bridge, runlog
    from echinus.hw.mcap_log import read_mcap, write_mcap
    from echinus.model.robot import RobotSpec

    n = 900
    tau = 0.5 + 0.01 * np.arange(n)
    tel = [{"time_ms": int(round(tau[j] * 1000)), "host_time": float(tau[j] + 2.0), "attitude": [1.0, 0, 0, 0],
            "duty": [1.0 if (j // 100) % 2 else -1.0] * 12, "heading": 0.1, "mode": "run",
            "leg_extension_m": [0.01 * (j % 7)] * 12, "faults": []} for j in range(n)]
    cap = 0.6 + np.arange(200) / 30.0
    pos = np.column_stack([cap + 2.05, cap, 0.01 * cap, np.zeros_like(cap)])
    res = bridge.BridgeResult(pos[:, 0], pos[:, 2:], np.zeros(len(cap)), tel, "reached", 0.0, 0, n, 0, pos[:, 1])
    runlog.write_robot_run(tmp_path / "r", res, RobotSpec.paper12(), Route.line(1.0), GaitParams(),
                           camera_latency=0.05)
    back = read_mcap(write_mcap(tmp_path / "r"), tmp_path / "back")
    n1, d1 = read_csv(tmp_path / "r" / "trajectory.csv")
    n2, d2 = read_csv(back / "trajectory.csv")
    for name in ("t", "cmd_0", "imu_quat_0", "camera_0", "camera_t", "leg_est_0"):
        np.testing.assert_array_equal(d1[:, n1.index(name)], d2[:, n2.index(name)], err_msg=name)


def test_export_refuses_what_is_not_a_run_folder(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["export", str(tmp_path), "--mcap"]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["export", str(tmp_path)]) == 2
    assert "--mcap" in capsys.readouterr().err


def test_sweep_trials_as_mcap_on_request(tmp_path: pathlib.Path) -> None:
    """`echinus sweep --mcap` ([sweep] mcap = true does the same): every computed trial as
    OUT/mcap/<trial_id>.mcap, read back with mcap's reader: its summary is the trial's row (seed, completion,
    outcome), one message per row on every channel, the centre ends where the row's completion puts it."""
    pq = pytest.importorskip("pyarrow.parquet", reason="the sweep writes parquet: pip install 'echinus[sweep]'")
    from echinus.tuning.sweep_spec import SweepSpec
    from echinus.util.validation import ConfigError

    sweep = tmp_path / "sweep.toml"
    sweep.write_text('[base.run]\nplant = "nominal"\ntimeout = 8.0\n[base.path]\npoints = [[0.0, 0.0], [0.2, 0.0]]\n'
                     '[sweep]\nmode = "grid"\nseeds = 2\nstuck_time = 5.0\n[sweep.grid]\n"gait.alpha_deg" = [25.0]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(sweep), "--out", str(out), "--jobs", "1", "--quiet", "--mcap"]) == 0
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert len(rows) == 2
    assert sorted(p.stem for p in (out / "mcap").glob("*.mcap")) == sorted(r["trial_id"] for r in rows)
    for r in rows:
        topics, msgs = _read(out / "mcap" / f"{r['trial_id']}.mcap")
        s = msgs["/echinus/summary"][0][1]
        assert (s["sweep_trial_id"], s["seed"], s["completion"]) == (r["trial_id"], r["seed"], r["completion"])
        assert msgs["/echinus/events"][-1][1] == {"t": msgs["/echinus/legs"][-1][1]["t"], "kind": "end",
                                                  "detail": r["outcome"]}
        n = len(msgs["/echinus/legs"])
        assert n > 100 and all(len(msgs[k]) == n for k in ("/echinus/centre", "/echinus/contacts", "/echinus/imu"))
        end = msgs["/echinus/centre"][-1][1]
        assert abs(end["x"] - r["completion"] * 0.2) < 0.05  # the line's projection of the last centre
    before = {p: p.stat().st_mtime_ns for p in (out / "mcap").iterdir()}
    assert main(["sweep", str(sweep), "--out", str(out), "--jobs", "1", "--quiet", "--mcap"]) == 0  # all done
    assert {p: p.stat().st_mtime_ns for p in (out / "mcap").iterdir()} == before
    assert SweepSpec.from_toml(sweep).mcap is False
    assert SweepSpec.from_dict({"sweep": {"mcap": True, "grid": {"gait.alpha_deg": [25.0]}}}).mcap is True
    with pytest.raises(ConfigError, match="sweep.mcap = 'yes' must be true or false"):
        SweepSpec.from_dict({"sweep": {"mcap": "yes", "grid": {"gait.alpha_deg": [25.0]}}})
