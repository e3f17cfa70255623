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
from echinus.sim import stability
from echinus.sim.faults import Faults
from echinus.sim.world import DEFAULT_DT, World
from echinus.util import validation as v

SIM_KEYS = {"dt", "duration", "seed", "position", "orientation", "leg_lengths", "velocity", "angular_velocity",
            "record_every"}


MAX_RECORD_BYTES = 4 * 2**30
"""Most memory a recording may take [B]; a larger one is refused before simulating, naming what it needs."""


def record_bytes(n_records: int, n_legs: int) -> int:
    """Bytes a rollout of ``n_records`` rows holds (the rows and their concatenation: x2)."""
    return 2 * 8 * int(n_records) * (14 + 6 * n_legs)


# The tables that describe a world, in scenario and run files alike: name -> loader (table, source).
WORLD_TABLES: dict[str, Any] = {"robot": RobotSpec.from_dict, "terrain": Terrain.from_dict,
                                "contact": ContactParams.from_dict, "faults": Faults.from_dict}


@dataclass
class Scenario:
    """A passive simulation. Every value is checked here, whichever way it arrives (a file, a keyword,
    a command-line override): dt [s], duration [s], record_every [s], seed, and the recording's size."""

    robot: RobotSpec = field(default_factory=RobotSpec.paper12)
    terrain: Terrain = field(default_factory=Terrain.flat)
    contact: ContactParams = field(default_factory=ContactParams)
    dt: float = DEFAULT_DT  # [s]
    duration: float = 5.0  # [s]
    seed: int = 0
    record_every: float = 0.01  # [s]
    initial: dict[str, Any] = field(default_factory=dict)
    source: str | None = None
    faults: Faults = field(default_factory=Faults)  # leg faults from t = 0 (echinus.sim.faults)

    def __post_init__(self) -> None:
        src = self.source
        self.dt = v.in_range(self.dt, "sim.dt", 0.0, 0.01, lo_open=True, source=src, unit="s")
        stability.check_dt(self.dt, self.robot, self.contact, src)
        try:
            self.faults.check(self.robot.n_legs, "scenario")
        except v.ConfigError as e:
            raise v.ConfigError(f"{src}: {e}" if src else str(e)) from None
        self.duration = v.in_range(self.duration, "sim.duration", 0.0, 1e6, lo_open=True, source=src, unit="s")
        self.record_every = v.in_range(self.record_every, "sim.record_every", self.dt, self.duration,
                                       source=src, unit="s")
        self.seed = v.seed(self.seed, "sim.seed", src)
        extra = sorted(set(self.initial) - (SIM_KEYS - {"dt", "duration", "seed", "record_every"}))
        if extra:
            raise v.ConfigError(f"{v.where(src, 'sim')}: unknown key(s) {extra}")
        need = record_bytes(self.records, self.robot.n_legs)
        if need > MAX_RECORD_BYTES:
            raise v.ConfigError(
                f"{v.where(src, 'sim')}: duration = {self.duration:g} s recorded every {self.record_every:g} s is "
                f"{self.records} records, {need / 2**30:.3g} GiB of memory (the limit is "
                f"{MAX_RECORD_BYTES / 2**30:g} GiB); raise sim.record_every or shorten sim.duration")

    @property
    def records(self) -> int:
        return max(1, int(round(self.duration / self.record_every)))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str | None = None, **overrides: Any) -> Scenario:
        """Build from a TOML document; ``overrides`` (duration, seed, dt, record_every: command-line
        flags) replace the [sim] values before the one check of all of them."""
        v.known_keys(data, {"robot", "terrain", "contact", "sim", "faults"}, "top level", source)
        kw: dict[str, Any] = {"source": source}
        kw.update(v.tables(data, WORLD_TABLES, source))
        sim = data.get("sim", {})
        if not isinstance(sim, dict):
            raise v.ConfigError(f"{v.where(source, 'sim')} must be a table")
        sim = dict(sim)
        v.known_keys(sim, SIM_KEYS, "sim", source)
        sim.update({k: val for k, val in overrides.items() if val is not None})
        for key in ("dt", "duration", "seed", "record_every"):
            if key in sim:
                kw[key] = sim.pop(key)
        return cls(initial=sim, **kw)

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str], **overrides: Any) -> Scenario:
        return cls.from_dict(v.load_toml(path, "scenario file"), str(path), **overrides)

    def world(self) -> World:
        w = World(self.robot, self.terrain, self.contact, self.dt, self.seed)
        init = dict(self.initial)
        try:
            w.reset(**init)
        except v.ConfigError as e:
            raise v.ConfigError(f"{v.where(self.source, 'sim')}: {e}") from None
        self.faults.apply_now(w)
        return w

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot": self.robot.to_dict(),
            "terrain": self.terrain.to_dict(),
            "contact": self.contact.to_dict(),
            "sim": {"dt": self.dt, "duration": self.duration, "seed": self.seed, "record_every": self.record_every,
                    **{k: np.asarray(val).tolist() for k, val in self.initial.items()}},
            **({"faults": self.faults.to_dict()} if self.faults else {}),
        }
