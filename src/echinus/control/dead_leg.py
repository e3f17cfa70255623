"""A dead leg (docs/gait.md "Dead legs", docs/learning.md "A dead leg"): a detector that names a stuck leg from
the robot's own signals, the tipping model's plan that never puts the dead foot down, and a host-side
controller that wraps the law (or the policy) and, once a leg is named, follows the plan to the route's end.

Off by default (``DeadLegParams.enabled``). Host side only: it runs on the Python loop
(``run_closed_loop(..., fast=False)``), not in the compiled loop or the firmware; ``LoopRun`` refuses it.

Signals: the IMU attitude q (as the law reads it), the commands this controller applied, its own leg-length
estimate (those commands integrated and clipped to the stroke, as the law's traverse estimate), the camera's
x, y and the yaw alignment's estimate. No plant truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.util import validation as v
from echinus.util.quat import quat_to_matrix

# ---- the tipping model ------------------------------------------------------------------------------------------


def faces(dirs: Any) -> tuple[list[tuple[int, int, int]], dict[tuple[int, int], list[int]]]:
    """The support triangles of a 12-leg (icosahedral) robot: triples of mutually adjacent legs (nearest
    neighbours, 63.4 deg apart), and for each edge (a, b), a < b, the two legs that close a triangle on it."""
    d = np.asarray(dirs, dtype=np.float64)
    c = d @ d.T
    near = c > 0.5 * float(np.max(np.where(c < 0.999, c, -1.0)))  # the nearest-neighbour shell (cos 63.4 deg)
    np.fill_diagonal(near, False)
    n = len(d)
    tri = [(a, b, e) for a in range(n) for b in range(a + 1, n) for e in range(b + 1, n)
           if near[a, b] and near[b, e] and near[a, e]]
    closing: dict[tuple[int, int], list[int]] = {}
    for t in tri:
        for i in range(3):
            a, b = sorted((t[i], t[(i + 1) % 3]))
            closing.setdefault((a, b), []).append(t[(i + 2) % 3])
    if n != 12 or len(tri) != 20 or any(len(x) != 2 for x in closing.values()):
        raise v.ConfigError(f"the tipping model needs the 12 icosahedral legs (20 triangles); these {n} legs "
                            f"give {len(tri)}")
    return tri, closing


def _seg_dist2(p: tuple[float, float], q: tuple[float, float], g: tuple[float, float]) -> float:
    """Squared distance (lattice units, the lattice's metric i^2 + j^2 + i j) of g from the segment p-q."""
    def far(i: float, j: float) -> float:
        return i * i + j * j + i * j
    di, dj = q[0] - p[0], q[1] - p[1]
    gi, gj = g[0] - p[0], g[1] - p[1]
    ll = far(di, dj)
    t = 0.0 if ll == 0.0 else min(1.0, max(0.0, (gi * di + gj * dj + 0.5 * (gi * dj + gj * di)) / ll))
    return far(gi - t * di, gj - t * dj)


def tip_plan(dirs: Any, start: dict[int, Any], dead: int, goal: Any, reach: float, radius: float = 4.0,
             through: bool = False) -> list[tuple[int, int, int]] | None:
    """Breadth-first search in the tipping model: the robot rests on a triangle of feet (a, b, c) at planar
    points; a tip over the edge (a, b) needs the third leg c to push and lands on (a, b, e), e the other leg
    closing (a, b), its foot at c's point mirrored across the edge. A dead leg can push nowhere, and a triangle
    with it is a trap (of its three edges only the one opposite it leads off it, and that one needs its push),
    so neither is allowed. ``start``: leg -> planar foot point of the start triangle. Returns the shortest list
    of tips (a, b, pusher) to a triangle whose centroid is within ``reach`` of ``goal`` (``through``: or whose
    last tip's centroid-to-centroid segment passes within ``reach``, the centre passing the goal mid-tip);
    None: none within ``radius`` of the start, the dead leg is on the start triangle, or the start is not a
    triangle of the model (three feet that are not mutual neighbours); [] : already there."""
    tri, closing = faces(dirs)
    legs = tuple(sorted(int(k) for k in start))
    if len(legs) != 3:
        raise v.ConfigError(f"tip_plan: the start triangle needs 3 legs, got {list(legs)}")
    if dead in legs or legs not in tri:
        return None
    # the feet land on the triangular lattice of the start triangle: integer coordinates (i, j) on the basis
    # e1 = P_b - P_a, e2 = P_c - P_a, where the tip's mirror image of c across (a, b) is a + b - c exactly
    pa, pb, pc = (np.asarray(start[k], dtype=np.float64)[:2] for k in legs)
    g = np.linalg.solve(np.column_stack([pb - pa, pc - pa]), np.asarray(goal, dtype=np.float64)[:2] - pa)
    gg = (float(g[0]), float(g[1]))
    edge = float(np.linalg.norm(pb - pa))
    r2, lim = (reach / edge) ** 2, (radius / edge) ** 2

    def far(i: float, j: float) -> float:  # squared distance in units of the edge (the lattice is equilateral)
        return i * i + j * j + i * j

    def centroid(key: Any) -> tuple[float, float]:
        return sum(t[1] for t in key) / 3.0, sum(t[2] for t in key) / 3.0

    key0: Any = ((legs[0], 0, 0), (legs[1], 1, 0), (legs[2], 0, 1))
    prev: dict[Any, Any] = {key0: None}
    frontier: list[Any] = [key0]
    while frontier:
        nxt: list[Any] = []
        for key in frontier:
            ci, cj = centroid(key)
            hit = far(ci - gg[0], cj - gg[1]) <= r2
            if not hit and through and prev[key] is not None:
                hit = _seg_dist2(centroid(prev[key][0]), (ci, cj), gg) <= r2
            if hit:
                out = []
                while prev[key] is not None:
                    key, tip = prev[key]
                    out.append(tip)
                return out[::-1]
            for m in range(3):
                c, ic, jc = key[m]
                (a, ia, ja), (b, ib, jb) = sorted((key[(m + 1) % 3], key[(m + 2) % 3]))
                pair = closing[(a, b)]
                e = pair[0] if pair[0] != c else pair[1]
                if c == dead or e == dead:
                    continue
                ie, je = ia + ib - ic, ja + jb - jc
                if far((ia + ib + ie) / 3.0, (ja + jb + je) / 3.0) > lim:
                    continue
                k2 = tuple(sorted(((a, ia, ja), (b, ib, jb), (e, ie, je))))
                if k2 not in prev:
                    prev[k2] = (key, (a, b, c))
                    nxt.append(k2)
        frontier = nxt
    return None


ROLES = ("side", "far", "wing", "back", "rest")  # the legs by their place about a trap triangle (roles())


def roles(dirs: Any, tri: Any, dead: int) -> dict[str, list[int]]:
    """The legs of a 12-leg robot resting on a trap triangle (dead, a, b), by their place relative to it:
    "side" the two healthy support legs a, b; "far" the leg across the edge (a, b) (where a tip off the dead
    foot lands); "wing" the two legs across the edges (dead, a), (dead, b); "back" the dead leg's fifth
    neighbour (behind it); "rest" the other five (the upper half). Symmetric under a <-> b, so a move in these
    roles needs no handedness."""
    tri_, closing = faces(dirs)
    t = sorted(int(k) for k in tri)
    if dead not in t or tuple(t) not in tri_:
        raise v.ConfigError(f"roles: {t} is not a triangle of the model with the dead leg {dead}")
    a, b = (k for k in t if k != dead)

    def other(x: int, y: int, not_: int) -> int:
        pair = closing[(min(x, y), max(x, y))]
        return pair[0] if pair[0] != not_ else pair[1]

    far, wings = other(a, b, dead), [other(dead, a, b), other(dead, b, a)]
    d = np.asarray(dirs, dtype=np.float64)
    c = d @ d.T
    near = [int(k) for k in np.argsort(-c[dead])[1:6]]  # its five nearest neighbours
    back = [k for k in near if k not in (a, b, *wings)]
    used = {dead, a, b, far, *wings, *back}
    return {"side": [a, b], "far": [far], "wing": wings, "back": back,
            "rest": [k for k in range(len(d)) if k not in used]}


def landing(dirs: Any, tip: tuple[int, int, int]) -> int:
    """The leg a tip (a, b, pusher) lands on: the other leg closing the edge (a, b)."""
    a, b, c = tip
    pair = faces(dirs)[1][(min(a, b), max(a, b))]
    return pair[0] if pair[0] != c else pair[1]


# ---- the controller's parameters ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class DeadLegParams:
    """The dead-leg detector and plan follower (off by default).

    enabled: wrap the law (or policy) in ``DeadLegLaw`` (host side: the Python loop only).
    known: a leg known to be dead from the start (an operator's word; -1: none, the detector names one).
    push_extension: [m] a push test: a support foot (one of the three lowest estimated feet) commanded out
        by this much of its estimated stroke in one push...
    sink_ratio: ... whose estimated foot sank below the other two support feet by this fraction of it (or
        more) has failed: the body did not give way to it.
    pushes: failed pushes of one leg, with no tipping push of it in between, that name it dead.
    reach: [m] the plan ends where the centre passes within this of the route's end (the tracker's
        goal_tolerance less a margin).
    tip_timeout: [s] a planned tip that has not left its triangle by then is given up (re-plan).
    settle: [s] after each tip every leg retracts this long before the next.
    """

    enabled: bool = False
    known: int = -1
    push_extension: float = 0.16
    sink_ratio: float = 0.65
    pushes: int = 1
    reach: float = 0.035
    tip_timeout: float = 10.0
    settle: float = 0.1

    def __post_init__(self) -> None:
        if int(self.known) != self.known or self.known < -1:
            raise v.ConfigError(f"dead_leg.known = {self.known!r} must be a leg index or -1 (none)")
        v.in_range(self.push_extension, "dead_leg.push_extension", 0.0, 0.3, lo_open=True, unit="m")
        v.in_range(self.sink_ratio, "dead_leg.sink_ratio", 0.0, 1.5, lo_open=True)
        if int(self.pushes) != self.pushes or not 1 <= self.pushes <= 10:
            raise v.ConfigError(f"dead_leg.pushes = {self.pushes!r} must be a whole number in [1, 10]")
        v.in_range(self.reach, "dead_leg.reach", 0.0, 0.5, lo_open=True, unit="m")
        v.positive(self.tip_timeout, "dead_leg.tip_timeout", unit="s")
        v.in_range(self.settle, "dead_leg.settle", 0.0, 5.0, unit="s")

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str | None = None) -> DeadLegParams:
        """A run file's ``[dead_leg]`` table (docs/formats.md): the fields above, checked."""
        v.known_keys(d, set(cls.__dataclass_fields__), "dead_leg", source=source)
        kw: dict[str, Any] = dict(d)
        if "enabled" in kw:
            kw["enabled"] = v.boolean(kw["enabled"], "dead_leg.enabled", source)
        try:
            return cls(**kw)
        except (v.ConfigError, TypeError, ValueError) as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


# ---- the detector -------------------------------------------------------------------------------------------------


class DeadLegDetector:
    """Names a stuck leg from its push test. A leg whose estimated foot is among the three lowest (it bears the
    robot) and that is commanded out pushes on the ground: if it is healthy, the body turns so that its foot
    stays on the ground, and its estimated foot keeps its height relative to the other two lowest feet (the
    IMU attitude and the estimate agree); if it is stuck, the estimate grows but nothing turns, and the
    estimated foot sinks below the others by about the estimated extension times its leg's slope. So: a push
    that reaches ``push_extension`` of estimated stroke with its foot sunk by at least ``sink_ratio`` of it
    has failed, and ``pushes`` failed pushes of a leg with no good one in between name it dead (the first
    leg named; a stuck leg does not come back). ``observe(q, u, dt)`` each tick with the attitude read at the
    tick and the commands applied in the previous one; returns the named leg or None."""

    def __init__(self, spec: RobotSpec, params: DeadLegParams) -> None:
        self.dirs = np.asarray(spec.leg_directions, dtype=np.float64)
        self.n, self.lo = spec.n_legs, float(spec.leg_length_min)
        self.stroke = float(spec.leg_length_max) - self.lo
        self.p = params
        self.reset()

    def reset(self) -> None:
        self.ext = np.zeros(self.n)  # [m] estimated extension above leg_length_min
        self.push = np.zeros(self.n)  # [m] estimated extension of the push under way
        self.h0: list[float | None] = [None] * self.n  # the foot's height over the other two where the push began
        self.failed = np.zeros(self.n, dtype=np.int64)
        self.decided = np.zeros(self.n, dtype=bool)  # this push already tested
        self.dead: int | None = self.p.known if self.p.known >= 0 else None
        self.dead_at: float | None = 0.0 if self.dead is not None else None
        self.t = 0.0

    def heights(self, q: Any) -> NDArray[np.float64]:
        """World z of each estimated foot relative to the centre at attitude q."""
        return (quat_to_matrix(np.asarray(q, dtype=np.float64)) @ self.dirs.T)[2] * (self.lo + self.ext)

    def lowest(self, q: Any) -> list[int]:
        """The three lowest estimated feet (ties by leg index) at attitude q."""
        return [int(k) for k in np.argsort(self.heights(q), kind="stable")[:3]]

    def integrate(self, u: Any, dt: float) -> NDArray[np.float64]:
        """The estimate after commands u for dt; returns each leg's estimated change [m]."""
        new = np.clip(self.ext + np.asarray(u, dtype=np.float64) * dt, 0.0, self.stroke)
        if self.dead is not None:  # a named leg is stuck: its commands do not move it
            new[self.dead] = self.ext[self.dead]
        d = new - self.ext
        self.ext = new
        return d

    def observe(self, q: Any, u: Any, dt: float) -> int | None:
        z0 = self.heights(q)
        low = [int(k) for k in np.argsort(z0, kind="stable")[:3]]  # where the feet were while u ran
        d = self.integrate(u, dt)
        z1 = self.heights(q)
        for k in range(self.n):
            if k in low and d[k] > 0.0:
                o = [j for j in low if j != k]
                if self.h0[k] is None:
                    self.h0[k], self.push[k], self.decided[k] = z0[k] - 0.5 * (z0[o[0]] + z0[o[1]]), 0.0, False
                self.push[k] += d[k]
                if not self.decided[k] and self.push[k] >= self.p.push_extension:
                    self.decided[k] = True
                    h0 = self.h0[k]
                    assert h0 is not None
                    sink = h0 - (z1[k] - 0.5 * (z1[o[0]] + z1[o[1]]))
                    if sink >= self.p.sink_ratio * self.push[k]:
                        self.failed[k] += 1
                        self.ext[k] -= self.push[k]  # a leg that did not give way did not make this push
                        self.h0[k], self.push[k] = z0[k] - 0.5 * (z0[o[0]] + z0[o[1]]), 0.0
                        if self.failed[k] >= self.p.pushes and self.dead is None:
                            self.dead, self.dead_at = k, self.t
                    else:
                        self.failed[k] = 0
            else:
                self.h0[k] = None
        self.t += dt
        return self.dead

    def replay(self, imu: Any, commands: Any, dt: float) -> tuple[int, int] | None:
        """The detector over a run's records (the attitude the law saw and the commands applied, tick by
        tick, as ``DeadLegLaw`` feeds it): (leg, tick) where it first names a leg, or None. A run of the
        inner law that it never fires on is, bit for bit, the run of ``DeadLegLaw`` around it."""
        self.reset()
        q, u = np.asarray(imu, dtype=np.float64), np.asarray(commands, dtype=np.float64)
        last = np.zeros(self.n)
        for k in range(len(q)):
            if self.observe(q[k], last, dt) is not None:
                return int(self.dead), k  # type: ignore[arg-type]
            last = u[k]
        return None


# ---- the controller -----------------------------------------------------------------------------------------------


class DeadLegLaw:
    """The law (``Gait``) or policy (``PolicyLaw``) with the dead-leg detector; until a leg is named its
    commands are the inner law's, bit for bit. Once one is named it follows ``tip_plan`` from the triangle the
    robot rests on (its three lowest estimated feet, at the camera's x, y) to the route's end: for the next tip
    (a, b, c) the pusher c extends and every other leg retracts until the three lowest feet change, then every
    leg retracts for ``settle`` s; a tip that lands elsewhere (or times out) re-plans. Where no plan exists (the
    dead foot under the robot: a trap in the model) or the plan is done, the inner law drives, and the plan is
    tried again whenever the resting triangle changes."""

    def __init__(self, inner: Any, spec: RobotSpec, params: DeadLegParams, goal: Any) -> None:
        self.inner, self.spec, self.p = inner, spec, params
        self.goal = np.asarray(goal, dtype=np.float64)[:2]
        self.dirs = np.asarray(spec.leg_directions, dtype=np.float64)
        self.v = float(spec.leg_speed)
        faces(self.dirs)  # the 12 icosahedral legs, or a clear error now
        if params.known >= spec.n_legs:
            raise v.ConfigError(f"dead_leg.known = {params.known} is not a leg of this {spec.n_legs}-leg robot")
        self.detector = DeadLegDetector(spec, params)
        self.yaw = 0.0  # [rad] the yaw alignment's estimate (ClosedLoopController sets it)
        self.reset()

    @property
    def state(self) -> Any:
        return self.inner.state

    @property
    def params(self) -> Any:
        return self.inner.params

    def route(self, psi: float, psi_h: float | None = None) -> None:
        """The policy's route headings (PolicyLaw.route), passed through whole: the start row reads psi_h."""
        if hasattr(self.inner, "route"):
            self.inner.route(psi, psi_h)

    def reset(self) -> None:
        self.inner.reset()
        self.detector.reset()
        self.camera_xy: NDArray[np.float64] | None = None
        self.u_last = np.zeros(self.spec.n_legs)
        self.plan: list[tuple[int, int, int]] | None = None
        self.tried: tuple[int, ...] | None = None  # the triangle the last failed plan started on
        self.phase = ""  # "", "tip", "settle"
        self.driving = False  # the last commands were the plan's
        self.phase_t = 0.0
        self.tip: tuple[int, int, int] | None = None
        self.log: list[tuple[float, str, Any]] = []  # (time, event, detail): what it decided, for the study

    def camera(self, xy: Any) -> None:
        """The camera's newest x, y [m]."""
        self.camera_xy = np.asarray(xy, dtype=np.float64)[:2].copy()

    def _feet_xy(self, q: NDArray[np.float64], legs: list[int]) -> dict[int, NDArray[np.float64]]:
        c, s = math.cos(-self.yaw), math.sin(-self.yaw)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        r = rz @ quat_to_matrix(q)
        ln = self.spec.leg_length_min + self.detector.ext
        assert self.camera_xy is not None
        return {k: self.camera_xy + (r @ (self.dirs[k] * ln[k]))[:2] for k in legs}

    def __call__(self, q: Any, heading: Any, dt: float) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=np.float64)
        was = self.detector.dead
        dead = self.detector.observe(q, self.u_last, dt)
        t = self.detector.t
        if dead is not None and was is None:
            self.log.append((t, "named", dead))
        u = self._plan_step(q, dead, t) if dead is not None and self.camera_xy is not None else None
        if u is None:
            if self.driving:
                self._handback()
            u = np.asarray(self.inner(q, heading, dt), dtype=np.float64)
        else:
            self.driving = True
        self.u_last = u.copy()
        return u

    def _handback(self) -> None:
        """Back to the inner law: its own leg-length estimate (the policy's) from this controller's."""
        self.phase, self.tip, self.plan, self.driving = "", None, None, False
        if hasattr(self.inner, "length"):
            self.inner.length = [float(self.spec.leg_length_min + e) for e in self.detector.ext]

    def _plan_step(self, q: NDArray[np.float64], dead: int, t: float) -> NDArray[np.float64] | None:
        low = self.detector.lowest(q)
        tri = tuple(sorted(low))
        if self.phase == "tip":
            assert self.tip is not None
            if set(tri) == set(self.tip) and t - self.phase_t < self.p.tip_timeout:
                return self._push(self.tip[2])
            self.phase, self.phase_t = "settle", t
        if self.phase == "settle":
            if t - self.phase_t < self.p.settle:
                return np.full(self.spec.n_legs, -self.v)
            assert self.tip is not None
            a, b, c = self.tip
            if set(tri) == {a, b, landing(self.dirs, self.tip)} and self.plan:
                self.tip = self.plan.pop(0)
                self.phase, self.phase_t = "tip", t
                return self._push(self.tip[2])
            self.log.append((t, "landed" if not self.plan else "replan", tri))
            self.phase, self.tip, self.plan = "", None, None
        if self.tried == tri:  # no plan from here: the inner law until the triangle changes
            return None
        plan = tip_plan(self.dirs, self._feet_xy(q, list(tri)), dead, self.goal, self.p.reach, through=True)
        if not plan:
            self.tried = tri
            self.log.append((t, "no plan" if plan is None else "at the end", tri))
            return None
        self.tried = None
        self.log.append((t, "plan", len(plan)))
        self.plan = list(plan)
        self.tip = self.plan.pop(0)
        self.phase, self.phase_t = "tip", t
        return self._push(self.tip[2])

    def _push(self, c: int) -> NDArray[np.float64]:
        u = np.full(self.spec.n_legs, -self.v)
        u[c] = self.v
        return u


__all__ = ["ROLES", "DeadLegDetector", "DeadLegLaw", "DeadLegParams", "faces", "landing", "roles", "tip_plan"]
