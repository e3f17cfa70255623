"""The pile detour: a stall on the route is taken as impassable and passed to one side (off by default).

On boards the robot stalls rocking at or beside a pile, its escapes alternating sides and undoing each
other (docs/tuning.md, "Why board trials fail"). The detour uses only what the host knows, the camera
position and the tracker's progress along the route: when the progress gains less than ``progress`` [m]
in ``time`` [s], the heading goes to a waypoint ``offset`` [m] to one side of the route, ``ahead`` [m]
past the stall (in arc length), then to the route ``rejoin`` [m] past the stall; then the tracker takes
over again. A waypoint counts as passed within ``reach`` [m] or once the progress has passed its arc
length (the side waypoint: at least ``reach`` past the stall, so one level with or behind the stall,
``ahead`` <= 0, backs off first). A detour lasting ``limit`` [s] is abandoned, and unless the progress
has gained ``progress`` since the stall the next one starts at once. The side is the one the robot is on at the stall; a
new stall before the last detour's rejoin point takes the other side, ``grow`` x offset further out for
each earlier try there.

It only replaces the heading: the tracker keeps measuring the progress along the route itself, so the
stuck watchdog and the scoring see what they saw without it. The law and a learned policy both get it
(it is the controller's, not the law's).

The slope guard (``slope`` >= 0 [deg]; off by default, and then every detour as without it): on a climb a
stall of ``time`` happens too, and the side trip does not help there. At each camera frame the controller's
own ground estimate, the plane through its three lowest estimated feet (gait.hpp ``lowest_plane``: the
policy's slope signals along and across its heading, or the law's traverse estimate in the world frame; a law
without the traverse keeps none and is refused), gives the ground's rise as a horizontal vector (its length
the sine of the inclination). One reading jumps by degrees as the lowest feet change, so the vector is
low-passed over ``slope_filter`` [s] (0: the newest reading), and no detour starts while its length exceeds
sin(``slope``). A detour under way goes on; the watch is not touched, so once the ground reads flatter a stall
that has lasted ``time`` starts one at once.

C++ twin: cpp/include/echinus/detour.hpp (Detour::update, bit-equal; run in the compiled loop).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from echinus.util import validation as v


@dataclass(frozen=True)
class DetourParams:
    """The detour's settings; ``time`` < 0 = off (the default: every result as without it)."""

    time: float = -1.0  # [s] no `progress` along the route for this long starts a detour; < 0 = off
    progress: float = 0.05  # [m]
    offset: float = 0.4  # [m] the side waypoint's distance from the route
    ahead: float = 0.3  # [m] the side waypoint's arc length past the stall (<= 0: level with or behind it)
    rejoin: float = 0.6  # [m] the rejoin point's arc length past the stall
    reach: float = 0.1  # [m] a waypoint this near is passed
    limit: float = 30.0  # [s] a detour this long is abandoned
    grow: float = 0.5  # the offset grows by grow x offset per earlier try at the same place
    slope: float = -1.0  # [deg] the guard: no detour starts while the ground estimate is steeper; < 0 = off
    slope_filter: float = 0.0  # [s] the guard's low-pass time constant; 0 = the newest reading

    def __post_init__(self) -> None:
        if self.time >= 0.0:
            v.in_range(self.time, "detour.time", 0.5, 3600.0, unit="s")
        v.positive(self.progress, "detour.progress", unit="m")
        v.positive(self.offset, "detour.offset", unit="m")
        v.in_range(self.ahead, "detour.ahead", -1.0, 2.0, unit="m")
        if self.rejoin <= max(self.ahead, self.reach):
            raise v.ConfigError(f"detour.rejoin = {self.rejoin!r} m must exceed detour.ahead = {self.ahead!r} m "
                                f"and detour.reach = {self.reach!r} m (the route is rejoined past the side waypoint)")
        v.positive(self.reach, "detour.reach", unit="m")
        v.positive(self.limit, "detour.limit", unit="s")
        v.in_range(self.grow, "detour.grow", 0.0, 10.0)
        if self.slope >= 0.0:
            v.in_range(self.slope, "detour.slope", 0.0, 45.0, unit="deg")
        v.in_range(self.slope_filter, "detour.slope_filter", 0.0, 600.0, unit="s")

    @property
    def guarded(self) -> bool:
        """The slope guard is on (it needs the controller's ground estimate)."""
        return self.enabled and self.slope >= 0.0

    @property
    def slope_sin(self) -> float:
        """The guard's threshold as the sine of the inclination (< 0 = off), as the compiled loop takes it."""
        return math.sin(math.radians(self.slope)) if self.slope >= 0.0 else -1.0

    @property
    def enabled(self) -> bool:
        return self.time >= 0.0

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str | None = None) -> DetourParams:
        known = set(cls.__dataclass_fields__)
        v.known_keys(d, known, "detour", source=source)
        try:
            return cls(**{k: float(x) for k, x in d.items()})
        except v.ConfigError as e:  # name the file too
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None

    def to_dict(self) -> dict[str, float]:
        """Every setting; the guard's two only when it is on (summaries without it as before)."""
        guard = ("slope", "slope_filter")
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if self.slope >= 0.0 or k not in guard}

    def core_args(self) -> tuple[float, ...]:
        """The arguments of ``_core.Loop.set_detour``."""
        return (self.time, self.progress, self.offset, self.ahead, self.rejoin, self.reach, self.limit, self.grow,
                self.slope_sin, self.slope_filter)


def ground_rise(n: tuple[float, float, float]) -> tuple[float, float]:
    """The rise of a ground with upward normal ``n`` (not normalised): -n_xy / |n|, the uphill direction times
    the sine of the inclination (0 for n = 0), as engine.hpp ground_rise."""
    nn = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    return (-n[0] / nn if nn > 1e-12 else 0.0, -n[1] / nn if nn > 1e-12 else 0.0)


class Detour:
    """The detour's state (detour.hpp ``Detour``), updated at every camera frame after the tracker."""

    def __init__(self, cfg: DetourParams) -> None:
        self.cfg = cfg
        self.reset()

    def reset(self) -> None:
        self.active, self.leg, self.side, self.tries, self.count = False, 0, 0, 0, 0
        self.s0 = self.start_t = self.watch_t = self.watch_s = 0.0
        self.end_s = -1.0
        self.wp = (0.0, 0.0)
        self.rp = (0.0, 0.0)
        self.ground = (0.0, 0.0)  # the guard's low-passed rise of the ground (sines)
        self.incline, self.incline_t, self.have_incline = 0.0, 0.0, False  # |ground|; the last reading's time
        self.guarded = 0  # camera frames on which the guard held back a detour that would have started
        self._sin = self.cfg.slope_sin

    def update(self, path: Any, s: float, t: float, p: Any, rise: tuple[float, float] = (0.0, 0.0)) -> float | None:
        """The heading [rad] while a detour steers (progress ``s``, centre ``p`` at camera time ``t``; ``rise``:
        the controller's rise of the ground, read only with the guard on), else None."""
        c = self.cfg
        if c.time < 0.0:
            return None
        if self._sin >= 0.0:
            if not self.have_incline or c.slope_filter <= 0.0:
                self.ground = (rise[0], rise[1])
            else:
                k = (t - self.incline_t) / c.slope_filter
                k = 1.0 if k > 1.0 else k
                g = self.ground
                self.ground = (g[0] + k * (rise[0] - g[0]), g[1] + k * (rise[1] - g[1]))
            g = self.ground
            self.incline = math.sqrt(g[0] * g[0] + g[1] * g[1])
            self.have_incline, self.incline_t = True, t
        px, py = float(p[0]), float(p[1])
        if not self.active:
            if s > self.watch_s + c.progress:
                self.watch_t, self.watch_s = t, s
                return None
            if t - self.watch_t <= c.time:
                return None
            if self._sin >= 0.0 and self.incline > self._sin:  # on a slope: no detour
                self.guarded += 1
                return None
            self._start(path, s, t, px, py)
        if self.leg == 0:
            dx, dy = self.wp[0] - px, self.wp[1] - py
            if math.sqrt(dx * dx + dy * dy) <= c.reach or s >= self.s0 + max(c.ahead, c.reach):
                self.leg = 1
        if self.leg == 1:
            dx, dy = self.rp[0] - px, self.rp[1] - py
            if math.sqrt(dx * dx + dy * dy) <= c.reach or s >= self.s0 + c.rejoin - c.reach:
                if s >= self.end_s:
                    self.tries = 0
                self._finish(s, t)
                return None
        if t - self.start_t > c.limit:  # abandoned: the watch keeps the stall's time (the next goes at once)
            self.active = False
            return None
        g = self.wp if self.leg == 0 else self.rp
        return math.atan2(g[1] - py, g[0] - px)

    def _start(self, path: Any, s: float, t: float, px: float, py: float) -> None:
        c = self.cfg
        f = path.point_at(s)
        tg = path.tangent_at(s)
        cross = float(tg[0]) * (py - float(f[1])) - float(tg[1]) * (px - float(f[0]))  # > 0: left of the route
        if self.tries > 0 and s < self.end_s:
            self.side = -self.side
        else:
            self.tries = 0
            self.side = 1 if cross >= 0.0 else -1
        off = float(self.side) * c.offset * (1.0 + c.grow * float(self.tries))
        a = path.point_at(s + c.ahead)
        ta = path.tangent_at(s + c.ahead)
        self.wp = (float(a[0]) - off * float(ta[1]), float(a[1]) + off * float(ta[0]))
        r = path.point_at(s + c.rejoin)
        self.rp = (float(r[0]), float(r[1]))
        self.s0 = s
        self.end_s = s + c.rejoin - c.reach
        self.start_t = t
        self.leg = 0
        self.active = True
        self.tries += 1
        self.count += 1

    def _finish(self, s: float, t: float) -> None:
        self.active = False
        self.watch_t, self.watch_s = t, s


__all__ = ["Detour", "DetourParams", "ground_rise"]
