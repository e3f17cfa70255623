"""The calibrated plant: the ``[model]`` table of a run file (echinus's own model of the robot, as
``echinus calibrate`` writes it into model.toml) and the World it builds, with per-leg speed gains."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.model.terrain import Terrain
from echinus.sim.world import World
from echinus.util import validation as v


@dataclass
class ModelTable:
    """``[model]`` of a run file: echinus's own model of the robot, used wherever echinus simulates
    itself (gait generation, ``--plant nominal``); prototypes are still drawn around ``[contact]``.
    contact: ContactParams; leg_gains: per-leg speed gains [-] (leg i moves at g_i x command)."""

    contact: ContactParams
    leg_gains: NDArray[np.float64] | None = None

    @classmethod
    def from_dict(cls, table: dict[str, Any], robot: RobotSpec, source: str | None = None) -> ModelTable:
        v.known_keys(table, {"k_n", "c_n", "k_s", "c_s", "mu_s", "leg_gains"}, "model", source)
        t = dict(table)
        gains = t.pop("leg_gains", None)
        contact = ContactParams.from_dict(t, source)
        g = None
        if gains is not None:
            g = v.vector(gains, "model.leg_gains", robot.n_legs, source)
            bad = np.flatnonzero((g < 0.5) | (g > 1.5))
            if bad.size:
                i = int(bad[0])
                raise v.ConfigError(f"{v.where(source, f'model.leg_gains[{i}]')} = {g[i]:g} is outside the "
                                    "allowed range [0.5, 1.5]")
        return cls(contact, g)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(self.contact.to_dict())
        if self.leg_gains is not None:
            d["leg_gains"] = [float(x) for x in self.leg_gains]
        return d

    def make_plant(self, robot: RobotSpec, terrain: Terrain | None, dt: float, seed: int) -> Any:
        from echinus.sim.plants import SimPlant

        return gained_world(robot, terrain, self.contact, self.leg_gains, dt, SimPlant, seed)


def gained_world(robot: RobotSpec, terrain: Terrain | None, contact: ContactParams, gains: Any, dt: float,
                 cls: Any = World, seed: int = 0) -> Any:
    """A ``cls`` (World or a subclass, built as ``cls(robot, terrain, contact, dt, seed)``) whose leg i
    moves at ``gains[i]`` x its command [-]; ``gains`` None: the plain world. The robot's speed clamp is
    raised to the fastest gain, so that a gain above 1 is not cut back to the nominal leg speed (as for
    the prototype plant)."""
    if gains is None:
        return cls(robot, terrain, contact, dt, seed)
    g = np.asarray(gains, dtype=np.float64)
    fast = RobotSpec(**{**robot.__dict__, "leg_speed": robot.leg_speed * max(1.0, float(np.max(g)))})
    w = cls(fast, terrain, contact, dt, seed)
    w.set_leg_gains(g)
    return w


__all__ = ["ModelTable", "gained_world"]
