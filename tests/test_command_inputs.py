"""The newer commands as hard to break as the old ones (issue 24): tune, sweep, calibrate, gait files,
[faults], --prototype, robot, the UDP source and echinus.envs. Each bad input is a clear error (or a
warning that reaches the screen), never a traceback and never a silently wrong result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from echinus.cli import main
from echinus.util.validation import ConfigError, known_keys

pytest.importorskip("pyarrow.parquet", reason="the sweep writes parquet: pip install 'echinus[sweep]'")

SWEEP = """
[base.run]
plant = "nominal"
timeout = 4.0
[base.path]
points = [[0.0, 0.0], [0.1, 0.0]]
[sweep]
seeds = 1
[sweep.grid]
{grid}
"""


def _err(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return err


# ---------------------------------------------------------------- one loading path
def test_a_typo_key_gets_a_suggestion() -> None:
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['alpah_deg'\] \(did you mean 'alpha_deg'\?\)"):
        known_keys({"alpah_deg": 1}, {"alpha_deg", "beta_deg"}, "gait", "g.toml")


@pytest.mark.parametrize("command", ["tune", "sweep"])
def test_binary_and_mistyped_files_are_named(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "c.toml"
    f.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff")
    extra = ["--out", str(tmp_path / "o")]
    assert main([command, str(f), *extra]) == 2
    assert f"{f}: a binary file" in _err(capsys)
    f.write_bytes(b"\xff\xfe[tune]\n")
    assert main([command, str(f), *extra]) == 2
    assert "not a text (UTF-8)" in _err(capsys)
    f.write_text("tune = 3\n" if command == "tune" else "sweep = 3\n")
    assert main([command, str(f), *extra]) == 2
    assert f"{f}: {command} = 3 must be a table" in _err(capsys)


def test_sweep_counts_of_the_wrong_type_are_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text('[sweep]\nmode = "random"\ndraws = "ten"\n[sweep.random]\n"gait.alpha_deg" = {uniform = [10, 20]}\n')
    assert main(["sweep", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "sweep.draws = 'ten' is not an integer" in _err(capsys)


def test_tune_with_one_parameter_is_refused_clearly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.toml"
    f.write_text("[params]\nalpha_deg = [10.0, 30.0]\n")
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "CMA-ES needs at least 2" in _err(capsys)


def test_a_truncated_tune_checkpoint_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.toml"
    f.write_text("[tune]\ngenerations = 1\n")
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "checkpoint.pkl").write_bytes(b"\x80\x04\x95\x10\x00")
    assert main(["tune", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "checkpoint.pkl: a damaged or foreign tune checkpoint" in _err(capsys)


# ---------------------------------------------------------------- sweep
def test_sweep_grid_key_typo_is_an_error_before_any_trial(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.format(grid='"gait.alpah_deg" = [10.0, 20.0]'))
    out = tmp_path / "o"
    assert main(["sweep", str(f), "--out", str(out), "--jobs", "1", "--quiet"]) == 2
    assert "did you mean 'alpha_deg'" in _err(capsys)
    assert not (out / "results.parquet").exists() and not list(out.glob("parts/*"))


def test_sweep_with_invalid_rows_says_how_many_and_why_and_fails(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.format(grid='"gait.alpha_deg" = [20.0, 89.5]'))  # 89.5 >= beta: refused per trial
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--jobs", "1", "--quiet"]) == 1
    err = _err(capsys)
    assert "1 trial(s) invalid" in err and "1 x " in err and "alpha" in err


@pytest.mark.parametrize(("table", "want"), [
    ('[sweep]\nmode = "random"\n[sweep.random]\n"gait.alpha_deg" = {uniform = [1, "a"]}', "uniform = 'a' is not a"),
    ('[sweep]\nmode = "random"\n[sweep.random]\n"gait.alpha_deg" = {loguniform = [-1, 3]}', "loguniform = -1 is out"),
    ('[sweep]\nmode = "random"\n[sweep.random]\n"gait.dead_stalls" = {int = [1.5, 3]}', "int = 1.5 is not an int"),
    ('[sweep.grid]\n"gait.alpha_deg" = [[1, 2]]', "alpha_deg[0] = [1, 2] must be a number, a string or a boolean"),
    ('[sweep.grid]\n"run.seed" = [1, 2]', "key 'run.seed' cannot be swept"),
    ('[sweep]\nseeds = {split = "x", n = 2}', "sweep.seeds: split = 'x' is unknown")])
def test_sweep_axes_are_checked_before_any_trial(table: str, want: str, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.split("[sweep]")[0] + table + "\n")
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--jobs", "1", "--quiet"]) == 2
    assert want in _err(capsys)


def test_a_grid_axis_of_mixed_types_is_written_as_text(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    f = tmp_path / "s.toml"
    f.write_text(SWEEP.format(grid='"run.plant" = ["nominal", 3]'))
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), "--jobs", "1", "--quiet"]) == 1  # 3: invalid
    rows = pq.read_table(tmp_path / "o" / "results.parquet").to_pylist()
    assert sorted(r["run.plant"] for r in rows) == ["3", "nominal"]
    outcome = {r["run.plant"]: r["outcome"] for r in rows}
    assert outcome["3"] == "invalid" and outcome["nominal"] != "invalid"


@pytest.mark.parametrize(("flag", "value", "want"), [("--limit", "-1", "--limit = -1 is outside"),
                                                     ("--jobs", "100000", "--jobs = 100000 is outside")])
def test_sweep_counts_are_bounded(flag: str, value: str, want: str, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.format(grid='"gait.alpha_deg" = [10.0, 20.0]'))
    assert main(["sweep", str(f), "--out", str(tmp_path / "o"), flag, value, "--quiet"]) == 2
    assert want in _err(capsys)
    assert not list((tmp_path / "o").glob("parts/*"))


def test_a_truncated_results_file_on_resume_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SWEEP.format(grid='"gait.alpha_deg" = [10.0]'))
    out = tmp_path / "o"
    assert main(["sweep", str(f), "--out", str(out), "--jobs", "1", "--quiet"]) == 0
    data = (out / "results.parquet").read_bytes()
    (out / "results.parquet").write_bytes(data[: len(data) // 2])
    assert main(["sweep", str(f), "--out", str(out), "--jobs", "1", "--quiet"]) == 2
    assert "results.parquet: a damaged sweep results file" in _err(capsys)


# ---------------------------------------------------------------- calibrate
@pytest.mark.parametrize(("extra", "want"), [(["--windows", "0"], "--windows = 0 is outside"),
                                             (["--iterations", "-1"], "--iterations = -1 is outside"),
                                             (["--hold", "imu_yaw_offset=nan"], "--hold imu_yaw_offset = nan"),
                                             (["r1", "--holdout", "r1"], "--holdout r1 is also a fitted run")])
def test_calibrate_arguments_are_checked_first(extra: list[str], want: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # the run folders need not exist: the arguments fail first
    assert main(["calibrate", "r0", *extra, "--out", "o"]) == 2
    assert want in _err(capsys)


def test_calibrate_refuses_a_run_given_twice_and_a_bad_out_before_the_fit(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "r").mkdir()
    assert main(["calibrate", str(tmp_path / "r"), str(tmp_path / "r" / "."), "--out", str(tmp_path / "o")]) == 2
    assert "is given twice" in _err(capsys)
    (tmp_path / "f").write_text("x")
    assert main(["calibrate", str(tmp_path / "r"), "--out", str(tmp_path / "f")]) == 2
    assert "--out" in _err(capsys)  # the out folder fails before the (missing) run is even read


def test_a_run_without_its_summary_is_refused(tmp_path: Path) -> None:
    from echinus.calibration.logs import load_run

    (tmp_path / "trajectory.csv").write_text("t [s]\n0.01\n")
    with pytest.raises(ConfigError, match="summary.json: no such file.*fitted as flat ground"):
        load_run(tmp_path)


# ---------------------------------------------------------------- runs, gait files, faults
def test_prototype_with_another_plant_is_refused_not_recorded() -> None:
    from echinus.eval.runs import RunConfig

    with pytest.raises(ConfigError, match=r"--prototype\) is for plant = 'prototype' only"):
        RunConfig(plant="nominal", prototype=3)
    assert RunConfig(plant="prototype", prototype=3).prototype == 3


def test_a_gait_file_whose_time_runs_backwards_is_refused(tmp_path: Path) -> None:
    import hashlib

    from echinus.control.gaitfile import GaitFile
    from echinus.eval.runs import RunConfig, gait_job

    cfg = RunConfig(plant="nominal", timeout=0.5)
    gait_job(cfg, tmp_path, progress=False)
    GaitFile.read(tmp_path / "gait.csv")  # as written: accepted
    lines = (tmp_path / "gait.csv").read_text().splitlines()
    lines[3], lines[4] = lines[4], lines[3]
    text = "\n".join(lines) + "\n"
    (tmp_path / "gait.csv").write_text(text)
    side = json.loads((tmp_path / "gait.json").read_text())
    side["csv_sha256"] = hashlib.sha256(text.encode()).hexdigest()
    (tmp_path / "gait.json").write_text(json.dumps(side))
    with pytest.raises(ConfigError, match="t running backwards or rows lost"):
        GaitFile.read(tmp_path / "gait.csv")


def test_fault_leg_states_the_robots_range_and_degrees_stay_degrees() -> None:
    from echinus.eval.runs import RunConfig

    with pytest.raises(ConfigError, match=r"leg = -1 is outside the allowed range \[0, 11\] \(the robot's 12 legs\)"):
        RunConfig.from_dict({"faults": {"legs": [{"leg": -1, "kind": "stuck"}]}}, "f.toml")
    with pytest.raises(ConfigError, match=r"leg = 12 is outside the allowed range \[0, 11\]"):
        RunConfig.from_dict({"faults": {"legs": [{"leg": 12, "kind": "stuck"}]}}, "f.toml")
    with pytest.raises(ConfigError, match=r"yaw_misalignment_deg = 200 is outside .*\[-180, 180\] deg"):
        RunConfig.from_dict({"faults": {"yaw_misalignment_deg": 200}}, "f.toml")


def test_sizes_are_refused_before_allocation() -> None:
    from echinus.control.routes import Route
    from echinus.model.robot import RobotSpec

    with pytest.raises(ConfigError, match=r"n = 10000000 is outside the allowed range \[6, 1024\]"):
        RobotSpec.preset("fibonacci10000000")
    with pytest.raises(ConfigError, match=r"the path is 1e\+07 m long; the limit is 10000 m"):
        Route([[0.0, 0.0], [1e7, 0.0]])


def test_a_gait_the_firmware_refuses_is_named_before_a_sil_run() -> None:
    from echinus.control.gait import GaitParams
    from echinus.eval.runs import firmware_gait_check

    firmware_gait_check(GaitParams())
    with pytest.raises(ConfigError, match=r"g.toml: gait.stall_time = 7.95 is outside what the firmware accepts"):
        firmware_gait_check(GaitParams(stall_time=7.95), "g.toml")


def test_a_sil_run_refuses_a_robot_the_firmware_was_not_built_for() -> None:
    from echinus.eval.runs import firmware_robot_check
    from echinus.model.robot import RobotSpec

    firmware_robot_check(RobotSpec.paper12())
    slow = RobotSpec.from_dict({"preset": "paper12", "leg_speed": 0.005})
    with pytest.raises(ConfigError, match=r"r.toml: robot: plant = 'sil' runs the firmware built for 'paper12'"):
        firmware_robot_check(slow, "r.toml")
    with pytest.raises(ConfigError, match="32 legs"):
        firmware_robot_check(RobotSpec.nozaki32())


def test_the_firmwares_own_refusal_stops_a_sil_run(firmware_build: object, tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from echinus.eval import runs

    monkeypatch.setattr(runs, "firmware_gait_check", lambda *_a: None)  # only the firmware's ACK is left
    f = tmp_path / "r.toml"
    f.write_text('[run]\nplant = "sil"\ntimeout = 1.0\npath = "line"\n[gait]\nstall_time = 7.95\n')
    assert main(["run", "--config", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "the firmware refused the GAIT parameters (bad value)" in _err(capsys)
    assert not (tmp_path / "o" / "summary.json").exists()  # no summary recording a gait that was not used


def test_a_firmware_refusal_of_the_gait_is_an_error() -> None:
    from echinus.eval.runs import RunConfig, _check_gait_ack
    from echinus.hw import wire

    _check_gait_ack([wire.ACK_OK], RunConfig())
    with pytest.raises(ConfigError, match=r"the firmware refused the GAIT parameters \(bad value\)"):
        _check_gait_ack([wire.ACK_BAD_VALUE], RunConfig())
    with pytest.raises(ConfigError, match="never acknowledged"):
        _check_gait_ack([], RunConfig())


# ---------------------------------------------------------------- robot, UDP
@pytest.mark.parametrize(("extra", "want"), [
    (["--port", "/dev/nonexistent"], "--port /dev/nonexistent: no such device"),
    (["--port", "/dev/null", "--baud", "0"], "--baud 0 is not a serial baud")])
def test_robot_port_and_baud_are_checked(extra: list[str], want: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "p.csv"
    csv.write_text("t,x,y\n0,0,0\n")
    assert main(["robot", *extra, "--position-source", f"csv:{csv}", "--out", str(tmp_path / "o")]) == 2
    assert want in _err(capsys)


def test_a_udp_fix_far_in_the_future_is_dropped_not_poisoning() -> None:
    from echinus.hw import sources

    src = sources.UdpSource("127.0.0.1", 0)
    try:
        assert src._check(b"1e300,0,0", "127.0.0.1") == ("malformed", None)
        assert src._check(b"5.0,0.1,0.2", "127.0.0.1") == ("", (5.0, 0.1, 0.2))
    finally:
        src.close()


# ---------------------------------------------------------------- envs
def test_env_action_shape_and_order_errors_are_clear() -> None:
    pytest.importorskip("gymnasium")
    from echinus.envs import EchinusEnv

    env = EchinusEnv(action_mode="law", settle=0.0)
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(12,\); the action space expects shape \(2,\)"):
        env.step(np.zeros(12))
    with pytest.raises(ValueError, match="must be finite"):
        env.step(np.array([np.nan, 0.0]))
    env.step(np.zeros(2))


def test_vector_env_action_shape_and_order_errors_are_clear() -> None:
    pytest.importorskip("gymnasium")
    from echinus.envs import EchinusVectorEnv

    ve = EchinusVectorEnv(2, settle=0.0, action_period=0.01)
    with pytest.raises(RuntimeError, match=r"EchinusVectorEnv.step\(\) before reset\(\)"):
        ve.step(np.zeros((2, 12)))
    ve.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions has shape \(12,\); the action space expects shape \(2, 12\)"):
        ve.step(np.zeros(12))
    ve.step(np.zeros((2, 12)))


@pytest.mark.parametrize(("kw", "want"), [({"dt": 0.0}, r"dt = 0.0 is outside the allowed range \(0, 0.002\] s"),
                                          ({"action_period": 1e-6}, r"action_period = 1e-06 is outside .*\[0.0005,"),
                                          ({"action_period": 1e9}, "action_period = 1000000000.0 is outside"),
                                          ({"settle": float("nan")}, "settle = nan must be finite"),
                                          ({"robot": "paper12"}, "robot = 'paper12' must be a RobotSpec")])
def test_env_arguments_are_checked_by_name(kw: dict[str, object], want: str) -> None:
    pytest.importorskip("gymnasium")
    from echinus.envs import EchinusEnv, EchinusVectorEnv

    for make in (EchinusEnv, lambda **k: EchinusVectorEnv(2, **k)):
        with pytest.raises((ConfigError, TypeError), match=want):
            make(**kw)
    with pytest.raises(ConfigError, match=r"num_envs = 1000000000 is outside the allowed range \[1, 65536\]"):
        EchinusVectorEnv(10**9)  # refused before 45 GiB of observation space is allocated


def test_a_binary_run_log_is_named_as_binary(tmp_path: Path) -> None:
    from echinus.calibration.logs import load_run

    (tmp_path / "trajectory.csv").write_bytes(b"\x00\x01\x02" * 100)
    (tmp_path / "summary.json").write_text('{"config": {}}')
    with pytest.raises(ConfigError, match=r"trajectory.csv: a binary file, not a text \(UTF-8\) CSV file$"):
        load_run(tmp_path)


def test_robot_refuses_a_users_folder_in_its_run_folder_before_driving(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    csv = tmp_path / "p.csv"
    csv.write_text("t,x,y\n0,0,0\n")
    (tmp_path / "o" / "summary.json").mkdir(parents=True)
    assert main(["robot", "--port", "/dev/null", "--position-source", f"csv:{csv}", "--out", str(tmp_path / "o")]) == 2
    assert "summary.json there is a folder that this command did not write" in _err(capsys)
