"""Events of a closed-loop run (docs/control.md, "Events and outcomes"), one definition for the compiled
loop and the Python reference.

An event with time T fires at the start of the first control tick k with t_k = k * tick >= T, before
that tick's camera read:

- ``Push``: ``kind="impulse"``: linear impulse ``size`` [N s] along ``direction`` [rad, from world x
  towards y; ``elevation`` [rad] above the ground plane, default 0] at the centre; ``kind="force"``: a
  force of ``size`` [N] along that direction from T to T + duration [s].
- ``ObstacleAppears``: the tracker replans its path around ``obstacle`` (``Tracker.add_obstacle``).
- ``stuck_time`` [s]: the stuck watchdog: at every camera frame, if the tracker's progress has gained
  less than ``stuck_progress`` [m] for longer than stuck_time, the run ends "stuck".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from echinus.control.tracker import BoxObstacle, CircleObstacle
from echinus.util import validation as v

IMPULSE, WRENCH, PAUSE, LEG_FAULT = 0, 1, 2, 3  # engine.hpp EventKind
OUTCOMES = ("running", "reached", "stuck", "fell", "timeout")  # engine.hpp Outcome


@dataclass(frozen=True)
class Push:
    time: float
    size: float
    direction: float = 0.0
    kind: str = "impulse"
    duration: float = 0.0
    elevation: float = 0.0

    def __post_init__(self) -> None:
        v.nonneg(self.time, "push.time", unit="s")
        v.in_range(self.elevation, "push.elevation", -math.pi / 2, math.pi / 2, unit="rad")
        v.finite(self.size, "push.size")
        v.finite(self.direction, "push.direction")
        if self.kind not in ("impulse", "force"):
            raise v.ConfigError(f"push.kind = {self.kind!r} is unknown; allowed: impulse, force")
        v.nonneg(self.duration, "push.duration", unit="s")

    def vector(self) -> np.ndarray:
        c = math.cos(self.elevation)
        return self.size * np.array([c * math.cos(self.direction), c * math.sin(self.direction),
                                     math.sin(self.elevation)])


@dataclass(frozen=True)
class ObstacleAppears:
    time: float
    obstacle: Any

    def __post_init__(self) -> None:
        v.nonneg(self.time, "obstacle.appear_at", unit="s")
        if not isinstance(self.obstacle, (CircleObstacle, BoxObstacle)):
            raise v.ConfigError(f"obstacle = {self.obstacle!r} is not a CircleObstacle or BoxObstacle")


@dataclass(frozen=True)
class Events:
    pushes: tuple[Push, ...] = ()
    obstacles: tuple[ObstacleAppears, ...] = ()
    stuck_time: float | None = None
    stuck_progress: float = 0.05
    _list: list[tuple[float, int, Any, Any, Any]] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.stuck_time is not None:
            v.positive(self.stuck_time, "stuck_time", unit="s")
        v.positive(self.stuck_progress, "stuck_progress", unit="m")
        z = np.zeros(3)
        out: list[tuple[float, int, Any, Any, Any]] = []
        for p in self.pushes:
            if p.kind == "impulse":
                out.append((p.time, IMPULSE, p.vector(), z, None))
            else:
                out += [(p.time, WRENCH, p.vector(), z, None), (p.time + p.duration, WRENCH, z, z, None)]
        out += [(o.time, PAUSE, z, z, o.obstacle) for o in self.obstacles]
        object.__setattr__(self, "_list", sorted(out, key=lambda e: e[0]))  # stable: same-time order kept

    def schedule(self) -> list[tuple[float, int, Any, Any, Any]]:
        """(time, kind, a, b, obstacle) sorted by time: what the loop fires."""
        return list(self._list)


def fire(event: tuple[float, int, Any, Any, Any], plant: Any, tracker: Any) -> None:
    """Apply one event in Python (the reference loop; obstacles in the compiled loop too)."""
    _, kind, a, b, obstacle = event
    if kind == IMPULSE:
        plant.apply_impulse(a, b)
    elif kind == WRENCH:
        plant.set_external_wrench(a, b)
    elif kind == LEG_FAULT:  # a = (leg, speed factor, force limit [N]): echinus.sim.faults
        plant.set_leg_fault(int(a[0]), float(a[1]), float(a[2]))
    else:
        tracker.add_obstacle(obstacle)
