"""``echinus robot --config run.toml``: the run file of ``echinus run`` read for a real robot.

The same tables (docs/formats.md, "Run files"), each either honoured on the robot or refused with an error
naming the key, so that nothing in the file is silently dropped:

- honoured: [path] / run.path (the tracker's path), run.controller ("closed": the firmware's law with the
  tracker on the host; "open": a gait file streamed as LEGS frames, ``--gait``), run.timeout, [gait] (sent
  as GAIT; checked here against the firmware's fixed-point limits, [wire] of defaults.toml), [sensors]
  (camera_latency: the log's clock relation; imu_rate must be the firmware's 100 Hz; the noise figures
  describe simulated sensors and must be left at their defaults), [yaw_align] (the host's estimator,
  hw.bridge.run_robot), [terrain] and [contact] (recorded in the run folder for ``echinus calibrate``);
- refused: run.plant, run.seed, run.prototype, run.dt, run.fast, [faults], [model], [detour], [dead_leg],
  [pile_move] (simulation only) and a [robot] other than the one the firmware is generated for
  (RobotSpec.paper12(), robot_config.h).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any

from echinus.control.gait import GaitParams
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.eval.runs import RunConfig
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.util import defaults as D
from echinus.util import validation as v

SIM_ONLY_RUN_KEYS = {"plant": "the robot is the plant", "seed": "a robot has no simulated noise or draw to seed",
                     "prototype": "the robot is the prototype", "dt": "the simulator's step",
                     "fast": "the firmware runs the law"}


SIM_ONLY_TABLES = {"faults": "injected faults are the simulator's", "model": "a calibrated model is for simulation",
                   "detour": "the pile detour runs in the simulated closed loop only; the robot's host tracker "
                             "(hw.bridge) does not have it yet",
                   "dead_leg": "the dead-leg controller runs on the simulator's Python closed loop only; the robot's "
                               "host (hw.bridge) does not have it yet",
                   "pile_move": "the pile move runs in the simulated closed loop only; the robot's host tracker "
                                "(hw.bridge) does not have it yet"}


FIRMWARE_IMU_RATE = 100.0  # [Hz] the IMU is set to 100 Hz; the firmware's law runs at each packet


@dataclass
class RobotRunConfig:
    """What a robot run takes from a run file (defaults: those of ``echinus run``)."""

    path: Route = field(default_factory=lambda: Route.preset("s"))
    controller: str = "closed"
    timeout: float | None = None
    gait: GaitParams = field(default_factory=GaitParams)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    yaw_align: YawAlignParams = field(default_factory=YawAlignParams)
    terrain: Terrain = field(default_factory=Terrain.flat)
    contact: ContactParams = field(default_factory=ContactParams)
    robot: RobotSpec = field(default_factory=RobotSpec.paper12)
    source: str | None = None

    @classmethod
    def from_toml(cls, file: str | os.PathLike[str]) -> RobotRunConfig:
        return cls.from_dict(v.load_toml(file, "run file"), str(file))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> RobotRunConfig:
        run = data.get("run", {})
        if isinstance(run, dict):
            for key, why in SIM_ONLY_RUN_KEYS.items():
                if key in run:
                    raise v.ConfigError(f"{v.where(source, 'run.' + key)} = {v.show(run[key])}: a robot run cannot "
                                        f"honour it ({why}); remove it for `echinus robot`")
        for key, why in SIM_ONLY_TABLES.items():
            if key in data:
                raise v.ConfigError(f"{v.where(source, key)}: a robot run cannot honour this table ({why}); "
                                    "remove it for `echinus robot`")
        cfg = RunConfig.from_dict(data, source)  # every key checked exactly as `echinus run` does
        if cfg.robot.to_dict() != RobotSpec.paper12().to_dict():
            raise v.ConfigError(f"{v.where(source, 'robot')}: the firmware is generated for RobotSpec.paper12() "
                                "(firmware/src/robot_config.h); another robot needs its own firmware "
                                "(tools/gen_defaults.py, make -C firmware): remove the table")
        check_sensors(cfg.sensors, data.get("sensors", {}), source)
        check_gait(cfg.gait, cfg.robot, source)
        return cls(path=cfg.path, controller=cfg.controller, timeout=cfg.timeout, gait=cfg.gait, sensors=cfg.sensors,
                   yaw_align=cfg.yaw_align, terrain=cfg.terrain, contact=cfg.contact, robot=cfg.robot, source=source)


def check_sensors(sensors: SensorConfig, table: dict[str, Any], source: str | None) -> None:
    """[sensors] on a robot: the real sensors are what they are; only what the host uses may be set."""
    if sensors.imu_rate != FIRMWARE_IMU_RATE:
        raise v.ConfigError(f"{v.where(source, 'sensors.imu_rate')} = {sensors.imu_rate:g} Hz: the firmware runs "
                            f"the law at the IMU's {FIRMWARE_IMU_RATE:g} Hz (set on the IMU, docs/robot.md)")
    for key in ("imu_noise_deg", "imu_yaw_drift_deg_per_min", "camera_noise", "camera_dropout", "camera_rate"):
        if key in table and table[key] != D.SENSORS[key]:
            raise v.ConfigError(f"{v.where(source, 'sensors.' + key)} = {v.show(table[key])}: describes a simulated "
                                "sensor; a robot's is measured, not set (remove it for `echinus robot`)")


def check_gait(gait: GaitParams, spec: RobotSpec, source: str | None) -> None:
    """The firmware's GAIT limits beyond GaitParams' own ([wire] of defaults.toml, docs/protocol.md), each
    refused with its key instead of the robot's bare ACK "bad value"."""
    w = D.WIRE
    speed = gait.speed(spec)
    checks = [
        ("leg_speed", speed, w["speed_min_fraction"] * spec.leg_speed <= speed <= spec.leg_speed * (1 + 1e-9),
         f"[{w['speed_min_fraction'] * spec.leg_speed:g}, {spec.leg_speed:g}] m/s"),
        ("stall_time", gait.stall_time, gait.stall_time < w["time_max"], f"< {w['time_max']:g} s"),
        ("kick_duration", gait.kick_duration, gait.kick_duration < w["time_max"], f"< {w['time_max']:g} s"),
        ("escape_duration", gait.escape_duration, gait.escape_duration < w["time_max"], f"< {w['time_max']:g} s"),
        ("kick_angle_deg", gait.kick_angle_deg, math.radians(gait.kick_angle_deg) < w["kick_angle_max"],
         f"< {math.degrees(w['kick_angle_max']):.2f} deg"),
        ("escape_angle_deg", gait.escape_angle_deg, math.radians(gait.escape_angle_deg) <= w["kick_angle_max"],
         f"<= {math.degrees(w['kick_angle_max']):.2f} deg"),
        ("drift_gain", gait.drift_gain, gait.drift_gain <= w["drift_gain_max"], f"<= {w['drift_gain_max']:g}"),
        ("still_distance", gait.still_distance, gait.still_distance <= w["still_distance_max"],
         f"<= {w['still_distance_max']:g} centre heights"),
        ("escape_gain", gait.escape_gain, gait.escape_gain <= w["escape_gain_max"],
         f"<= {w['escape_gain_max']:g} centre heights"),
    ]
    for key, value, ok, allowed in checks:
        if not ok:
            raise v.ConfigError(f"{v.where(source, 'gait.' + key)} = {value:g}: outside what the firmware's "
                                f"fixed-point law takes ({allowed}; docs/protocol.md GAIT)")


__all__ = ["RobotRunConfig", "check_gait", "check_sensors"]
