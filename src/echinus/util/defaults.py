"""The project's defaults, defined once in the packaged ``echinus/data/defaults.toml``.

Sections: ``gait`` (the gait law's parameters, echinus.control.gait.GaitParams), ``sensors`` (the
prototype's IMU and camera figures, echinus.control.sensors.SensorConfig), ``yaw_align`` (the host's
IMU-to-camera yaw estimator, echinus.control.yaw_align.YawAlignParams), ``robot`` (the prototype's
constants, echinus.model.robot.RobotSpec.paper12, and which preset the firmware runs) and ``wire`` (the
host link's GAIT frame layout, echinus.hw.wire). Units are in the file's comments: lengths [m], speeds
[m/s], times [s], rates [Hz], angles [deg] where a key ends in ``_deg``, distances of the gait law in
centre heights. The C++ header, the firmware headers and the golden gait tables are generated from the
same file by tools/gen_defaults.py (docs/formats.md "Defaults").
"""

from __future__ import annotations

import tomllib
from importlib import resources
from typing import Any

from echinus.util import validation as v

SOURCE = "echinus/data/defaults.toml"


# Every key of every section with its type: float (finite), int, bool, str or a list of str.
SCHEMA: dict[str, dict[str, type]] = {
    "gait": {"law": str, "alpha_deg": float, "beta_deg": float, "stall_time": float, "kick_duration": float,
             "kick_angle_deg": float, "drift_gain": float, "steer_max_deg": float, "still_distance": float,
             "dead_stalls": int, "escape_kicks": int, "escape_gain": float, "escape_angle_deg": float,
             "escape_duration": float, "escape_retract": float, "traverse_grade_deg": float,
             "traverse_rate_deg": float, "traverse_switch_deg": float, "traverse_filter": float},
    "sensors": {"imu_rate": float, "imu_noise_deg": float, "imu_yaw_drift_deg_per_min": float,
                "camera_rate": float, "camera_noise": float, "camera_latency": float, "camera_dropout": float},
    "yaw_align": {"enabled": bool, "window": float, "noise_deg": float, "process_deg": float, "ratio_min": float,
                  "ratio_max": float},
    "robot": {"preset": str, "leg_length_min": float, "leg_length_max": float, "leg_speed": float,
              "force_limit": float, "mass": float, "leg_mass": float, "foot_radius": float},
    "wire": {"version": int, "gait_fields": list, "speed_min_fraction": float, "time_max": float,
             "kick_angle_max": float, "drift_gain_max": float, "still_distance_max": float,
             "escape_gain_max": float},
}


# The GAIT frame must carry every parameter of the law (else a host-side setting is silently ignored).
GAIT_FIELDS = ("alpha", "beta", "speed", "stall_time", "kick_duration", "kick_angle", "drift_gain", "steer_max",
               "still_distance", "dead_stalls", "escape_kicks", "escape_gain", "escape_angle", "escape_duration",
               "escape_retract")


def parse(text: str, source: str = SOURCE) -> dict[str, dict[str, Any]]:
    """The defaults in ``text`` (TOML), checked against SCHEMA; ConfigError names source and key."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise v.ConfigError(f"{source}: not valid TOML: {e}") from None
    v.known_keys(data, set(SCHEMA), "top level", source)
    out: dict[str, dict[str, Any]] = {}
    for section, keys in SCHEMA.items():
        table = data.get(section)
        if not isinstance(table, dict):
            raise v.ConfigError(f"{source}: [{section}] is missing")
        v.known_keys(table, set(keys), section, source)
        missing = sorted(set(keys) - set(table))
        if missing:
            raise v.ConfigError(f"{source}: [{section}] lacks {missing}")
        sec: dict[str, Any] = {}
        for key, kind in keys.items():
            x, name = table[key], f"{section}.{key}"
            if kind is float:
                sec[key] = v.finite(x, name, source)
            elif kind is bool:
                if not isinstance(x, bool):
                    raise v.ConfigError(f"{source}: {name} = {x!r} must be true or false")
                sec[key] = x
            elif kind is int:
                if not isinstance(x, int) or isinstance(x, bool) or x < 0:
                    raise v.ConfigError(f"{source}: {name} = {x!r} must be a non-negative integer")
                sec[key] = x
            elif kind is str:
                if not isinstance(x, str):
                    raise v.ConfigError(f"{source}: {name} = {x!r} must be a string")
                sec[key] = x
            else:
                if not isinstance(x, list) or not all(isinstance(s, str) for s in x):
                    raise v.ConfigError(f"{source}: {name} = {x!r} must be a list of strings")
                sec[key] = tuple(x)
        out[section] = sec
    fields = out["wire"]["gait_fields"]
    if sorted(fields) != sorted(GAIT_FIELDS):
        raise v.ConfigError(f"{source}: wire.gait_fields = {list(fields)!r} must list each of {list(GAIT_FIELDS)} "
                            "once (every parameter of the law)")
    return out


def load() -> dict[str, dict[str, Any]]:
    """The packaged defaults."""
    return parse(resources.files("echinus").joinpath("data/defaults.toml").read_text(encoding="utf-8"))


DEFAULTS = load()


GAIT: dict[str, Any] = DEFAULTS["gait"]


SENSORS: dict[str, Any] = DEFAULTS["sensors"]


YAW_ALIGN: dict[str, Any] = DEFAULTS["yaw_align"]


ROBOT: dict[str, Any] = DEFAULTS["robot"]


WIRE: dict[str, Any] = DEFAULTS["wire"]


__all__ = ["DEFAULTS", "GAIT", "GAIT_FIELDS", "ROBOT", "SCHEMA", "SENSORS", "SOURCE", "WIRE", "YAW_ALIGN", "load",
           "parse"]
