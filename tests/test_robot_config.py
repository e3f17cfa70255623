"""``echinus robot --config run.toml`` (issue 25): the run file's tables honoured on a robot, and what a
robot cannot honour refused with an error naming the file and key (eval.robot_config)."""

from __future__ import annotations

import math
import pathlib

import pytest

from echinus.cli import main
from echinus.eval.robot_config import RobotRunConfig
from echinus.util.validation import ConfigError


def _write(tmp_path: pathlib.Path, text: str) -> pathlib.Path:
    p = tmp_path / "run.toml"
    p.write_text(text)
    return p


def test_the_tables_of_run_are_honoured(tmp_path: pathlib.Path) -> None:
    p = _write(tmp_path, """
[run]
path = "line"
timeout = 30.0
[gait]
alpha_deg = 20.0
stall_time = 4.0
[sensors]
camera_latency = 0.08
[yaw_align]
window = 0.2
[terrain]
preset = "flat"
""")
    cfg = RobotRunConfig.from_toml(p)
    assert cfg.path.name == "line" and cfg.timeout == 30.0 and cfg.controller == "closed"
    assert cfg.gait.alpha == pytest.approx(math.radians(20.0)) and cfg.gait.stall_time == 4.0
    assert cfg.sensors.camera_latency == 0.08 and cfg.yaw_align.window == 0.2


@pytest.mark.parametrize("text, key", [
    ("[run]\nplant = 'prototype'\n", "run.plant"),
    ("[run]\nseed = 3\n", "run.seed"),
    ("[run]\ndt = 0.001\n", "run.dt"),
    ("[run]\nprototype = 2\n", "run.prototype"),
    ("[faults]\nyaw_misalignment = 0.5\n", "faults"),
    ("[detour]\ntime = 15.0\n", "detour"),
    ("[sensors]\nimu_rate = 200.0\n", "sensors.imu_rate"),
    ("[sensors]\ncamera_noise = 0.01\n", "sensors.camera_noise"),
    ("[gait]\nstall_time = 7.95\n", "gait.stall_time"),
    ("[gait]\nstill_distance = 2.5\n", "gait.still_distance"),
    ("[gait]\nescape_gain = 5.0\n", "gait.escape_gain"),
    ("[robot]\npreset = 'nozaki32'\n", "robot"),
])
def test_what_a_robot_cannot_honour_is_refused_naming_the_key(tmp_path: pathlib.Path, text: str, key: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=f"{p}.*{key}"):
        RobotRunConfig.from_toml(p)


def test_an_unknown_key_is_refused_as_by_run(tmp_path: pathlib.Path) -> None:
    with pytest.raises(ConfigError, match="unknown key"):
        RobotRunConfig.from_toml(_write(tmp_path, "[gait]\nalhpa_deg = 20.0\n"))


def test_cli_open_loop_config_needs_a_gait_file(tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _write(tmp_path, "[run]\ncontroller = 'open'\n")
    assert main(["robot", "--port", "/dev/null", "--config", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "give --gait" in capsys.readouterr().err
    q = _write(tmp_path, "[run]\nseed = 1\n")
    assert main(["robot", "--port", "/dev/null", "--config", str(q), "--position-source", "csv:x.csv",
                 "--out", str(tmp_path / "o")]) == 2
    assert "run.seed" in capsys.readouterr().err
