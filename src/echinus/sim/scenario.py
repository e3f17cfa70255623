"""Scenario files: a TOML document with [robot], [terrain], [contact] and [sim] tables.

Every table is optional; missing ones take the embedded defaults (the paper robot on flat ground).
See docs/formats.md for the keys.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import DEFAULT_DT, World
from echinus.util import validation as v

SIM_KEYS = {"dt", "duration", "seed", "position", "orientation", "leg_lengths", "velocity", "angular_velocity",
            "record_every"}


@dataclass
class Scenario:
    robot: RobotSpec = field(default_factory=RobotSpec.paper12)
    terrain: Terrain = field(default_factory=Terrain.flat)
    contact: ContactParams = field(default_factory=ContactParams)
    dt: float = DEFAULT_DT  # [s]
    duration: float = 5.0  # [s]
    seed: int = 0
    record_every: float = 0.01  # [s]
    initial: dict[str, Any] = field(default_factory=dict)
    source: str | None = None

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None) -> Scenario:
        v.known_keys(data, {"robot", "terrain", "contact", "sim"}, "top level", source)
        s = cls(source=source)
        if "robot" in data:
            s.robot = RobotSpec.from_dict(data["robot"], source)
        if "terrain" in data:
            s.terrain = Terrain.from_dict(data["terrain"], source)
        if "contact" in data:
            s.contact = ContactParams.from_dict(data["contact"], source)
        sim = dict(data.get("sim", {}))
        v.known_keys(sim, SIM_KEYS, "sim", source)
        s.dt = v.in_range(sim.pop("dt", DEFAULT_DT), "sim.dt", 0.0, 0.01, lo_open=True, source=source, unit="s")
        s.duration = v.in_range(sim.pop("duration", 5.0), "sim.duration", 0.0, 1e6, lo_open=True, source=source,
                                unit="s")
        s.record_every = v.in_range(sim.pop("record_every", 0.01), "sim.record_every", s.dt, s.duration,
                                    source=source, unit="s")
        seed = sim.pop("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise v.ConfigError(f"{v.where(source, 'sim.seed')} = {seed!r} must be an integer >= 0")
        s.seed = seed
        s.initial = sim
        return s

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> Scenario:
        return cls.from_dict(v.load_toml(path, "scenario file"), str(path))

    def world(self) -> World:
        w = World(self.robot, self.terrain, self.contact, self.dt, self.seed)
        init = dict(self.initial)
        try:
            w.reset(**init)
        except v.ConfigError as e:
            raise v.ConfigError(f"{v.where(self.source, 'sim')}: {e}") from None
        return w

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot.to_dict(),
            "terrain": self.terrain.to_dict(),
            "contact": self.contact.to_dict(),
            "sim": {"dt": self.dt, "duration": self.duration, "seed": self.seed, "record_every": self.record_every,
                    **{k: np.asarray(val).tolist() for k, val in self.initial.items()}},
        }
