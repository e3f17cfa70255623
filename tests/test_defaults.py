"""The defaults' one source (echinus/data/defaults.toml): the generated C++/firmware/golden files and the
protocol vectors are up to date (regenerated into a temporary directory and compared byte for byte), the
Python classes take their defaults from it, and the GAIT frame carries every parameter of the law."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import struct
import subprocess
import sys

import pytest

import echinus as ec
from echinus.control.gait import GaitParams
from echinus.control.sensors import SensorConfig
from echinus.hw import wire as P
from echinus.util import defaults as D
from echinus.util.validation import ConfigError

ROOT = pathlib.Path(__file__).resolve().parents[1]
GENERATED = ("cpp/include/echinus/defaults.hpp", "firmware/src/robot_config.h", "firmware/src/gait_wire.h",
             "cpp/tests/gait_golden.hpp")
PKG_TOML = ROOT / "src" / "echinus" / "data" / "defaults.toml"


def _run(args: list[str]) -> subprocess.CompletedProcess[str]:
    # the same echinus as this test imports (an installed one, or src/ on PYTHONPATH)
    env = {**os.environ, "PYTHONPATH": str(pathlib.Path(ec.__file__).resolve().parents[1])}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, env=env)


@pytest.mark.fp_sensitive  # the golden gait tables come from the NumPy law (computed with its baseline kernels)
def test_generated_files_are_up_to_date(tmp_path: pathlib.Path) -> None:
    r = _run([str(ROOT / "tools" / "gen_defaults.py"), "--out", str(tmp_path)])
    assert r.returncode == 0, r.stderr
    produced = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert produced == sorted(GENERATED)
    stale = [rel for rel in GENERATED if (tmp_path / rel).read_bytes() != (ROOT / rel).read_bytes()]
    assert not stale, f"stale generated files {stale}: run PYTHONPATH=src python tools/gen_defaults.py"
    assert _run([str(ROOT / "tools" / "gen_defaults.py"), "--check"]).returncode == 0


def test_check_mode_finds_a_stale_file(tmp_path: pathlib.Path) -> None:
    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import gen_defaults
    finally:
        sys.path.remove(str(ROOT / "tools"))
    gen_defaults.write(tmp_path)
    assert gen_defaults.stale(tmp_path) == []
    p = tmp_path / "firmware" / "src" / "gait_wire.h"
    p.write_text(p.read_text().replace("#define GAIT_LEN 61", "#define GAIT_LEN 41"))
    assert gen_defaults.stale(tmp_path) == ["firmware/src/gait_wire.h"]


def test_protocol_vectors_are_up_to_date(tmp_path: pathlib.Path) -> None:
    out = tmp_path / "protocol.json"
    r = _run([str(ROOT / "tests" / "vectors" / "generate.py"), "--out", str(out)])
    assert r.returncode == 0, r.stderr
    assert out.read_bytes() == (ROOT / "tests" / "vectors" / "protocol.json").read_bytes(), \
        "tests/vectors/protocol.json is stale: run tests/vectors/generate.py"


def test_gait_defaults_vector_carries_the_defaults() -> None:
    vec = json.loads((ROOT / "tests" / "vectors" / "protocol.json").read_text())
    assert vec["protocol_version"] == P.PROTOCOL_VERSION == D.WIRE["version"] == 5
    (f,) = [f for f in vec["frames"] if f["name"] == "gait defaults"]
    g = GaitParams()
    want = {"alpha": g.alpha, "beta": g.beta, "speed": g.speed(ec.RobotSpec.paper12()), "law": g.law,
            "stall_time": g.stall_time, "kick_duration": g.kick_duration, "kick_angle": math.radians(g.kick_angle_deg),
            "drift_gain": g.drift_gain, "steer_max": math.radians(g.steer_max_deg), "still_distance": g.still_distance,
            "dead_stalls": g.dead_stalls, "escape_kicks": g.escape_kicks, "escape_gain": g.escape_gain,
            "escape_angle": math.radians(g.escape_angle_deg), "escape_duration": g.escape_duration,
            "escape_retract": g.escape_retract}
    assert {k: v for k, v in f["args"].items() if k != "seq"} == want
    assert P.gait_params_frame(1, g, ec.RobotSpec.paper12()).hex() == f["hex"]


def test_python_defaults_come_from_the_toml() -> None:
    g, s, r = D.GAIT, D.SENSORS, D.ROBOT
    p = GaitParams()
    assert (p.law, p.alpha_deg, p.beta_deg, p.stall_time, p.kick_duration, p.kick_angle_deg, p.drift_gain,
            p.steer_max_deg, p.still_distance) == (g["law"], g["alpha_deg"], g["beta_deg"], g["stall_time"],
                                                   g["kick_duration"], g["kick_angle_deg"], g["drift_gain"],
                                                   g["steer_max_deg"], g["still_distance"])
    c = SensorConfig()
    assert c.imu_rate == s["imu_rate"] and c.camera_rate == s["camera_rate"]
    assert c.imu_noise == math.radians(s["imu_noise_deg"])
    assert c.imu_yaw_drift == math.radians(s["imu_yaw_drift_deg_per_min"]) / 60.0
    assert (c.camera_noise, c.camera_latency, c.camera_dropout) == (s["camera_noise"], s["camera_latency"],
                                                                    s["camera_dropout"])
    spec = ec.RobotSpec.preset(r["preset"])
    assert (spec.leg_length_min, spec.leg_length_max, spec.leg_speed, spec.force_limit, spec.mass,
            spec.foot_radius) == (r["leg_length_min"], r["leg_length_max"], r["leg_speed"], r["force_limit"],
                                  r["mass"], r["foot_radius"])


def test_gait_frame_carries_every_law_parameter() -> None:
    """Changing any GaitParams field changes the GAIT bytes, and decoding gives the value back: no
    host-side setting is silently dropped (version 1 had no still_distance, version 2 no dead_stalls,
    version 3 no escape)."""
    spec = ec.RobotSpec.paper12()
    base = GaitParams()
    changed = {"alpha_deg": 12.0, "beta_deg": 70.0, "leg_speed": 0.03, "law": "paper", "stall_time": 4.0,
               "kick_duration": 1.0, "kick_angle_deg": 30.0, "drift_gain": 0.5, "steer_max_deg": 10.0,
               "still_distance": 0.5, "dead_stalls": 3, "escape_kicks": 5, "escape_gain": 0.5,
               "escape_angle_deg": 120.0, "escape_duration": 5.0, "escape_retract": 1.5}
    host_only = {"traverse_grade_deg", "traverse_rate_deg", "traverse_switch_deg", "traverse_filter"}
    assert set(changed) | host_only == {f.name for f in dataclasses.fields(GaitParams)}
    with pytest.raises(P.ProtocolError, match="traverse_grade_deg"):  # refused, not silently dropped
        P.gait_params_frame(0, dataclasses.replace(base, traverse_grade_deg=4.0), spec)
    ref = P.gait_params_frame(0, base, spec)
    assert len(ref) == P.OVERHEAD + P.GAIT_LEN and P.GAIT_LEN == 61
    for name, value in changed.items():
        frame = P.gait_params_frame(0, dataclasses.replace(base, **{name: value}), spec)
        assert frame != ref, name
        (f,) = P.FrameDecoder().feed(frame)
        vals = dict(zip(P.GAIT_FIELDS, struct.unpack("<15f", f.payload[:60]), strict=True))
        if name == "still_distance":
            assert vals["still_distance"] == pytest.approx(0.5, rel=1e-7)
        if name == "dead_stalls":
            assert vals["dead_stalls"] == 3.0
        if name == "escape_kicks":
            assert vals["escape_kicks"] == 5.0
        if name == "escape_angle_deg":
            assert vals["escape_angle"] == pytest.approx(math.radians(120.0), rel=1e-7)
    assert P.FrameDecoder().feed(ref)[0].payload[-1] == 1  # omni


def test_cpp_header_is_freestanding() -> None:
    text = (ROOT / "cpp" / "include" / "echinus" / "defaults.hpp").read_text()
    assert "#include" not in text and "std::" not in text and "new " not in text
    assert "#include \"echinus/defaults.hpp\"" in (ROOT / "cpp" / "include" / "echinus" / "gait.hpp").read_text()


def test_bad_defaults_file_is_refused_with_file_and_key() -> None:
    text = PKG_TOML.read_text()
    with pytest.raises(ConfigError, match=r"defaults.toml: gait: unknown key\(s\) \['alpha'\]"):
        D.parse(text.replace("alpha_deg = 15.0", "alpha = 15.0"))
    with pytest.raises(ConfigError, match=r"x.toml: gait.stall_time = 'long' is not a number"):
        D.parse(text.replace("stall_time = 3.0", 'stall_time = "long"'), "x.toml")
    with pytest.raises(ConfigError, match=r"wire.gait_fields .* must list each of"):
        D.parse(text.replace(', "escape_retract"]', "]"))
    with pytest.raises(ConfigError, match=r"top level: unknown key\(s\) \['sensorz'\]"):
        D.parse(text.replace("[sensors]", "[sensorz]"))
    with pytest.raises(ConfigError, match=r"\[sensors\] lacks \['camera_dropout'\]"):
        D.parse(text.replace("camera_dropout = 0.05", ""))
    assert D.parse(text) == D.DEFAULTS
