"""The pile move: a stall on the route is answered with a short leg move instead of the law (off by default).

On boards the robot stalls rocking at or beside a pile: the law's escapes and the pile detour change only
the heading, and from the stall the same law undoes what each did (docs/learning.md, "A move off the pile").
The pile move is a MOVE: when the tracker's progress along the route gains less than ``progress`` [m] in
``time`` [s], the law is set aside for ``len(moves)`` phases of ``phase`` [s] each. In phase j every leg i
gets the speed

    u_i = speed x clip(b_j + d_j down_i + a_j ahead_i + s_j side x lateral_i, -1, 1)

where (ahead_i, lateral_i, -down_i) is the leg's direction in the heading frame of the IMU attitude (Eq. 17's
frame: ahead along the heading, lateral to its left, down along gravity), so the move is a feedback field
that follows the body as it rolls, the same for every leg (any leg count). ``side`` = +1 when the robot is
left of the route at the stall, else -1 (s_j > 0 pushes the feet on the route's side: the body goes away
from it). After the move the law takes over again, and the stall watch restarts from the move's end, so
a robot that is still stuck gets the move again ``time`` later. ``speed`` is the law's leg speed.

It uses what the robot has (the IMU attitude, the heading) and the host's progress along the route; the
tracker keeps measuring that progress, so the stuck watchdog and the scoring see the same rules. While a
move runs the law is not called (its timers and filters stand still), as in the IMU failsafe.

C++ twin: cpp/include/echinus/pile_move.hpp (PileMove::update / PileMove::command, bit-equal; the compiled loop).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.util import validation as v

MAX_PHASES = 6  # pile_move.hpp kMaxPhases
WEIGHTS = ("bias", "down", "ahead", "side")  # the columns of one phase's row


@dataclass(frozen=True)
class PileMoveParams:
    """The pile move's settings; ``time`` < 0 = off (the default: every result as without it)."""

    time: float = -1.0  # [s] progress gained < `progress` for this long starts a move; < 0 = off
    progress: float = 0.05  # [m]
    phase: float = 1.0  # [s] each phase's length
    # per phase: (bias, down, ahead, side) weights of the field
    moves: tuple[tuple[float, float, float, float], ...] = ((0.0, 1.0, 0.0, 0.0),)

    def __post_init__(self) -> None:
        if self.time >= 0.0:
            v.in_range(self.time, "pile_move.time", 0.5, 3600.0, unit="s")
        v.positive(self.progress, "pile_move.progress", unit="m")
        v.in_range(self.phase, "pile_move.phase", 0.05, 10.0, unit="s")
        if not 1 <= len(self.moves) <= MAX_PHASES:
            raise v.ConfigError(f"pile_move.moves has {len(self.moves)} phases; allowed: 1 to {MAX_PHASES} rows of "
                                f"{len(WEIGHTS)} numbers ({', '.join(WEIGHTS)})")
        for j, row in enumerate(self.moves):
            if len(row) != len(WEIGHTS):
                raise v.ConfigError(f"pile_move.moves[{j}] = {list(row)!r}: allowed: {len(WEIGHTS)} numbers "
                                    f"({', '.join(WEIGHTS)})")
            for name, x in zip(WEIGHTS, row, strict=True):
                v.in_range(float(x), f"pile_move.moves[{j}].{name}", -20.0, 20.0)

    @property
    def enabled(self) -> bool:
        return self.time >= 0.0

    @property
    def duration(self) -> float:
        """[s] One move."""
        return self.phase * len(self.moves)

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str | None = None) -> PileMoveParams:
        v.known_keys(d, set(cls.__dataclass_fields__), "pile_move", source)
        kw: dict[str, Any] = {}
        try:
            for k, x in d.items():
                if k == "moves":
                    if not isinstance(x, list | tuple) or not all(isinstance(r, list | tuple) for r in x):
                        raise v.ConfigError(f"pile_move.moves = {x!r}: allowed: a list of rows "
                                            f"[{', '.join(WEIGHTS)}]")
                    kw[k] = tuple(tuple(float(e) for e in r) for r in x)
                else:
                    kw[k] = float(x)
            return cls(**kw)
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        return {"time": self.time, "progress": self.progress, "phase": self.phase,
                "moves": [list(r) for r in self.moves]}

    def core_args(self, speed: float) -> tuple[Any, ...]:
        """The arguments of ``_core.Loop.set_pile_move`` (after the leg directions)."""
        return (self.time, self.progress, self.phase, speed,
                np.ascontiguousarray(np.asarray(self.moves, dtype=np.float64).ravel()))


class PileMove:
    """The pile move's state (pile_move.hpp ``PileMove``): ``update`` at every camera frame after the tracker,
    ``command`` at every IMU tick (the leg speeds while a move runs, else None: the law drives)."""

    def __init__(self, cfg: PileMoveParams, leg_directions: Any, speed: float) -> None:
        self.cfg = cfg
        self.dirs = [tuple(float(x) for x in row) for row in np.asarray(leg_directions, dtype=np.float64)]
        self.speed = float(speed)
        self.reset()

    def reset(self) -> None:
        self.active = False
        self.k = 0
        self.count = 0
        self.w: list[tuple[float, float, float, float]] = []
        self.watch_t = self.watch_s = 0.0

    def update(self, path: Any, s: float, t: float, p: Any) -> None:
        c = self.cfg
        if c.time < 0.0 or self.active:
            return
        if s > self.watch_s + c.progress:
            self.watch_t, self.watch_s = t, s
            return
        if t - self.watch_t <= c.time:
            return
        f = path.point_at(s)
        tg = path.tangent_at(s)
        px, py = float(p[0]), float(p[1])
        cross = float(tg[0]) * (py - float(f[1])) - float(tg[1]) * (px - float(f[0]))  # > 0: left of the route
        side = 1.0 if cross >= 0.0 else -1.0
        self.w = [(b, d, a, side * sd) for b, d, a, sd in c.moves]
        self.active, self.k = True, 0
        self.count += 1
        self.watch_t, self.watch_s = t + c.duration, s  # the watch restarts when the move ends

    def command(self, q: Any, heading: float, dt: float) -> NDArray[np.float64] | None:
        """The leg speeds of this tick (IMU attitude ``q``, the law's heading, tick ``dt``), or None."""
        if not self.active:
            return None
        j = int(float(self.k) * dt / self.cfg.phase)
        if j >= len(self.w):
            self.active = False
            return None
        self.k += 1
        b, wd, wa, ws = self.w[j]
        w, x, y, z = float(q[0]), float(q[1]), float(q[2]), float(q[3])
        a = y * y + z * z
        m0 = 1.0 - (a + a)
        a = x * y - w * z
        m1 = a + a
        a = x * z + w * y
        m2 = a + a
        a = x * y + w * z
        m3 = a + a
        a = x * x + z * z
        m4 = 1.0 - (a + a)
        a = y * z - w * x
        m5 = a + a
        a = x * z - w * y
        m6 = a + a
        a = y * z + w * x
        m7 = a + a
        a = x * x + y * y
        m8 = 1.0 - (a + a)
        ch, sh = math.cos(heading), math.sin(heading)
        u = np.empty(len(self.dirs))
        for i, (d0, d1, d2) in enumerate(self.dirs):
            wx = m0 * d0 + m1 * d1 + m2 * d2
            wy = m3 * d0 + m4 * d1 + m5 * d2
            wz = m6 * d0 + m7 * d1 + m8 * d2
            ahead = ch * wx + sh * wy
            lateral = -sh * wx + ch * wy
            g = b + wd * -wz + wa * ahead + ws * lateral
            u[i] = self.speed * min(max(g, -1.0), 1.0)
        return u


__all__ = ["MAX_PHASES", "PileMove", "PileMoveParams"]
