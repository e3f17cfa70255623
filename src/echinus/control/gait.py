"""The gait law (paper Sec. 3.2, Eq. 17-19) and its omnidirectional remedy, as a NumPy reference.

This module is the specification that the C++ header ``cpp/include/echinus/gait.hpp`` (which also runs
on the robot's atmega2560) must match exactly; see docs/gait.md for the derivation and the numbers.

Frames and conventions
----------------------
- Body attitude: unit quaternion (w, x, y, z), body -> world; world z is up.
- Heading ``psi`` [rad]: the commanded horizontal direction of travel, measured from world x towards y.
- Forward-direction frame (Eq. 17): origin at the base, x along the heading, z up, y = z cross x.
  Leg n's unit direction there is r_n = (i, j, k) = H(psi)^T R(q) d_n, with d_n the body-frame leg
  direction and H(psi) the rotation about z by psi.
- Leg speed v_n [m/s], positive = extension; the law only ever commands +v or -v (bang-bang, legs
  saturate at the stroke ends, as on the prototype which cannot sense leg length).

The four regions of Eq. (19) (alpha < beta, both in (0, 90) deg):
  1. k < 0 and i^2 + j^2 <  cos^2(alpha) and i >  -cos(beta): v_n = -v   (steep landing legs, not rear)
  2. k < 0 and i^2 + j^2 <  cos^2(alpha) and i <= -cos(beta): v_n = +v   (steep rear legs: push)
  3. otherwise (shallow or upper legs, k >= 0 included) and i <= 0: v_n = -v (rear legs shrink)
  4. otherwise and i > 0:                                         v_n = +v (front legs extend)
(The paper leaves i = 0 and k = 0 unassigned; we put i = 0 with the retracting rear legs and k = 0
with the shallow legs.)

The omnidirectional remedy (law="omni", the default): Eq. 19 evaluated at a steered heading, with a
stall watchdog, both driven by a rolling odometry from the attitude alone (no position needed):

0. Traverse (traverse_grade_deg > 0, at most 16 legs; off by default): the law steers from psi + trav
   instead of psi. Its ground estimate is the plane through the three lowest estimated feet (the law's own
   commands integrated into leg lengths, clipped to the stroke), low-passed; where the grade along
   psi + trav is steeper than traverse_grade_deg, trav turns off the fall line towards its side (a new
   traverse takes the nearer side) at traverse_rate_deg; where it is not, trav returns towards 0. When
   trav is more than traverse_switch_deg off psi on its side (the tracker's heading has swung back
   towards the route), the side flips and the heading turns through the fall line to the other side
   (a switchback). docs/gait.md "Traverse".
1. Rolling odometry. A body that rolls on flat ground by a small angle a about a horizontal axis
   moves its centre by h * a perpendicular to that axis (h = centre height): the world-frame
   rotation between consecutive attitudes, dq = q (x) conj(q_prev) -> angles (a_x, a_y) = 2 sgn(dq_w)
   (dq_x, dq_y), is a move of h * (a_y, -a_x). Three sums of it are kept, all in centre heights:
   ``drift``, the sideways part (positive = left of the heading), as a world-horizontal vector that
   is projected on the current heading's left axis every call (a new heading sees only the part that
   is sideways to it); ``moved``, the move since the robot last counted as moving; ``progress``, the
   move along the heading since the last kick. Sensor noise telescopes out of these sums.
2. Steering. Eq. 19 is evaluated at psi + clip(-drift_gain * drift, +-steer_max): the rolls are
   quantised (the robot can only tip over the edges of its support polygon, so on its own it follows
   the lattice direction nearest the heading), and the feedback error-diffuses them onto the line.
3. Stall watchdog. The bang-bang law is a function of the attitude (and heading) only, so when the
   body stops moving the commands stop changing, every leg runs into a stop, and the robot is at a
   fixed point of the closed loop. For the 12-leg robot this happens when the heading points within
   about +-20 deg of a vertex of the support face: the two symmetric rear legs push the body up onto
   that single front leg, where it stays propped (docs/gait.md). When the odometry has moved less
   than ``still_distance`` for ``stall_time``, the law adds s * kick_angle to the heading for
   ``kick_duration``. The side s: the other side (s = -s) if the robot rolled less than
   still_distance along the heading since the last kick (that kick did not get it off the dead
   point); else towards the heading line (s = -sign(drift)); with no drift at all, alternate.
4. Dead legs (dead_stalls > 0, off by default): GaitState.on_stall and arm_replan.
5. Escape (escape_kicks > 0): a stall after which the robot got less than escape_gain further along the
   heading is a failed kick; from the escape_kicks-th in a row on, the kick is an escape: escape_angle_deg
   for escape_duration (the first escape_retract seconds with every leg retracting). At a dead point
   the two symmetric rear pushers hold the body on its front leg; a 45 deg kick breaks the symmetry for
   a moment, but where the robot props on a board or climbs, it rolls back into the same trap, or two
   kicks undo each other; a sideways roll gets it out of the trap (docs/gait.md, "Escape").

State: the extend bits (diagnostic), two timers and a sign (as before), the previous attitude (4
numbers), drift (2), moved (2) and progress (1): 49 bytes on the MCU in float.

C++ twin: cpp/include/echinus/gait.hpp (the compiled law, bit-equal).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.model.robot import RobotSpec
from echinus.util import defaults as D
from echinus.util import validation as v
from echinus.util.quat import quat_to_matrix

LAWS = ("omni", "paper")


# Defaults: the packaged echinus/data/defaults.toml (the one source; docs/gait.md says how they were
# chosen); gait.hpp's make_params gets the same numbers from the generated echinus/defaults.hpp.
DEFAULT_LAW: str = D.GAIT["law"]


DEFAULT_ALPHA_DEG: float = D.GAIT["alpha_deg"]  # [deg]
DEFAULT_BETA_DEG: float = D.GAIT["beta_deg"]  # [deg]


DEFAULT_STALL_TIME: float = D.GAIT["stall_time"]  # [s] still (rolled < still_distance) for this long = a stall


DEFAULT_KICK_DURATION: float = D.GAIT["kick_duration"]  # [s] how long the heading kick lasts


DEFAULT_KICK_ANGLE_DEG: float = D.GAIT["kick_angle_deg"]  # [deg] size of the heading kick


DEFAULT_DRIFT_GAIN: float = D.GAIT["drift_gain"]  # [rad of heading per unit of drift (sideways / centre height)]


DEFAULT_STEER_MAX_DEG: float = D.GAIT["steer_max_deg"]  # [deg] largest steering offset from the drift


DEFAULT_STILL_DISTANCE: float = D.GAIT["still_distance"]  # [centre heights] rolled less = still
DEFAULT_DEAD_STALLS: int = D.GAIT["dead_stalls"]  # stalls a leg pushed through, no roll since = dead; 0 = off
DEFAULT_ESCAPE_KICKS: int = D.GAIT["escape_kicks"]  # failed kicks in a row before an escape; 0 = off
DEFAULT_ESCAPE_GAIN: float = D.GAIT["escape_gain"]  # [centre heights] rolled between two stalls = not stuck
DEFAULT_ESCAPE_ANGLE_DEG: float = D.GAIT["escape_angle_deg"]  # [deg] heading offset of an escape
DEFAULT_ESCAPE_DURATION: float = D.GAIT["escape_duration"]  # [s] length of an escape
DEFAULT_ESCAPE_RETRACT: float = D.GAIT["escape_retract"]  # [s] its first part: every leg retracts
DEFAULT_TRAVERSE_GRADE_DEG: float = D.GAIT["traverse_grade_deg"]  # [deg] steepest grade along the heading; 0 = off
DEFAULT_TRAVERSE_RATE_DEG: float = D.GAIT["traverse_rate_deg"]  # [deg/s] how fast the traverse turns
DEFAULT_TRAVERSE_SWITCH_DEG: float = D.GAIT["traverse_switch_deg"]  # [deg] this far off psi: switch sides
DEFAULT_TRAVERSE_FILTER: float = D.GAIT["traverse_filter"]  # [s] ground estimate's low-pass time constant


FNV_OFFSET = 2166136261
FNV_PRIME = 16777619


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the gait law.

    Attributes:
        alpha_deg: critical angle alpha of Fig. 5-d [deg], in (0, beta_deg).
        beta_deg: critical angle beta of Fig. 5-e [deg], in (alpha_deg, 90).
        leg_speed: commanded leg speed v [m/s]; None = the robot's ``RobotSpec.leg_speed``.
        law: ``"omni"`` (default; Eq. 19 with drift steering and the stall watchdog) or ``"paper"``
            (Eq. 19 exactly).
        stall_time: omni only: still (see still_distance) this long [s] triggers a kick, > 0.
        kick_duration: omni only: length of a kick [s], > 0.
        kick_angle_deg: omni only: heading offset during a kick [deg], in (0, 180).
        drift_gain: omni only: heading correction [rad] per unit of estimated sideways drift (drift
            in centre heights, from the rolling odometry), >= 0; 0 = no steering.
        steer_max_deg: omni only: limit of that correction [deg], in [0, 90).
        still_distance: omni only [centre heights], > 0: the robot counts as still while its rolling
            odometry moves less than this; a kick after which it rolled less than this far along the
            heading did not work (the next one goes to the other side).
        dead_stalls: omni only, in [0, 255]: a leg that was in the push role (region 2) at this many
            stalls and has not pushed in a roll since is held dead, and a push that only dead legs
            would make is re-planned onto the most rear healthy steep leg (module docstring); 0 = off.
        escape_kicks: omni only, in [0, 255]: after this many kicks in a row that each left the robot
            less than escape_gain further along the heading, a stall starts an escape (a kick of
            escape_angle_deg for escape_duration whose first escape_retract seconds retract every leg)
            instead of a kick; 0 = off (the law without it, bit for bit).
        escape_gain: [centre heights] > 0: rolled this far along the heading between two stalls = not stuck.
        escape_angle_deg: [deg] heading offset of an escape, in (0, 180].
        escape_duration: [s] > 0, the length of an escape.
        escape_retract: [s] in [0, escape_duration]: the escape's first part, every leg retracting.
        traverse_grade_deg: omni only [deg], in [0, 45): where the law's ground estimate says its heading
            climbs steeper than this, it turns off the fall line (a traverse, switching sides; module
            docstring step 0); 0 = off (the law without it, bit for bit).
        traverse_rate_deg: [deg/s] > 0, how fast the traverse turns the heading.
        traverse_switch_deg: [deg] in (0, 180): a traverse this far off the commanded heading switches sides.
        traverse_filter: [s] > 0, the time constant of the ground estimate's low-pass.
    """

    alpha_deg: float = DEFAULT_ALPHA_DEG
    beta_deg: float = DEFAULT_BETA_DEG
    leg_speed: float | None = None
    law: str = DEFAULT_LAW
    stall_time: float = DEFAULT_STALL_TIME
    kick_duration: float = DEFAULT_KICK_DURATION
    kick_angle_deg: float = DEFAULT_KICK_ANGLE_DEG
    drift_gain: float = DEFAULT_DRIFT_GAIN
    steer_max_deg: float = DEFAULT_STEER_MAX_DEG
    still_distance: float = DEFAULT_STILL_DISTANCE
    dead_stalls: int = DEFAULT_DEAD_STALLS
    escape_kicks: int = DEFAULT_ESCAPE_KICKS
    escape_gain: float = DEFAULT_ESCAPE_GAIN
    escape_angle_deg: float = DEFAULT_ESCAPE_ANGLE_DEG
    escape_duration: float = DEFAULT_ESCAPE_DURATION
    escape_retract: float = DEFAULT_ESCAPE_RETRACT
    traverse_grade_deg: float = DEFAULT_TRAVERSE_GRADE_DEG
    traverse_rate_deg: float = DEFAULT_TRAVERSE_RATE_DEG
    traverse_switch_deg: float = DEFAULT_TRAVERSE_SWITCH_DEG
    traverse_filter: float = DEFAULT_TRAVERSE_FILTER

    def __post_init__(self) -> None:
        beta = v.in_range(self.beta_deg, "beta_deg", 0.0, 90.0, lo_open=True, hi_open=True, unit="deg")
        alpha = v.in_range(self.alpha_deg, "alpha_deg", 0.0, 90.0, lo_open=True, hi_open=True, unit="deg")
        if alpha >= beta:
            raise v.ConfigError(
                f"alpha_deg = {self.alpha_deg!r} is outside the allowed range (0, beta_deg = {beta:g}) deg "
                "(alpha must be smaller than beta)"
            )
        object.__setattr__(self, "alpha_deg", alpha)
        object.__setattr__(self, "beta_deg", beta)
        if self.leg_speed is not None:
            object.__setattr__(self, "leg_speed", v.positive(self.leg_speed, "leg_speed", unit="m/s"))
        if self.law not in LAWS:
            raise v.ConfigError(f"law = {self.law!r} is unknown; allowed: {', '.join(LAWS)}")
        object.__setattr__(self, "stall_time", v.positive(self.stall_time, "stall_time", unit="s"))
        object.__setattr__(self, "kick_duration", v.positive(self.kick_duration, "kick_duration", unit="s"))
        object.__setattr__(
            self, "kick_angle_deg",
            v.in_range(self.kick_angle_deg, "kick_angle_deg", 0.0, 180.0, lo_open=True, hi_open=True, unit="deg"),
        )
        object.__setattr__(self, "drift_gain", v.nonneg(self.drift_gain, "drift_gain"))
        object.__setattr__(
            self, "steer_max_deg", v.in_range(self.steer_max_deg, "steer_max_deg", 0.0, 90.0, hi_open=True, unit="deg")
        )
        object.__setattr__(self, "still_distance", v.positive(self.still_distance, "still_distance"))
        object.__setattr__(self, "dead_stalls", v.integer(self.dead_stalls, "dead_stalls", 0, 255))
        object.__setattr__(self, "escape_kicks", v.integer(self.escape_kicks, "escape_kicks", 0, 255))
        object.__setattr__(self, "escape_gain", v.positive(self.escape_gain, "escape_gain"))
        object.__setattr__(
            self, "escape_angle_deg",
            v.in_range(self.escape_angle_deg, "escape_angle_deg", 0.0, 180.0, lo_open=True, unit="deg"),
        )
        object.__setattr__(self, "escape_duration", v.positive(self.escape_duration, "escape_duration", unit="s"))
        object.__setattr__(self, "escape_retract", v.in_range(self.escape_retract, "escape_retract", 0.0,
                                                              self.escape_duration, unit="s"))
        object.__setattr__(self, "traverse_grade_deg", v.in_range(self.traverse_grade_deg, "traverse_grade_deg", 0.0,
                                                                  45.0, hi_open=True, unit="deg"))
        object.__setattr__(self, "traverse_rate_deg", v.positive(self.traverse_rate_deg, "traverse_rate_deg",
                                                                 unit="deg/s"))
        object.__setattr__(self, "traverse_switch_deg", v.in_range(self.traverse_switch_deg, "traverse_switch_deg",
                                                                   0.0, 180.0, lo_open=True, hi_open=True, unit="deg"))
        object.__setattr__(self, "traverse_filter", v.positive(self.traverse_filter, "traverse_filter", unit="s"))

    @property
    def alpha(self) -> float:
        """alpha [rad]."""
        return math.radians(self.alpha_deg)

    @property
    def beta(self) -> float:
        """beta [rad]."""
        return math.radians(self.beta_deg)

    def speed(self, spec: RobotSpec) -> float:
        """The commanded leg speed v [m/s] for a robot."""
        return float(spec.leg_speed if self.leg_speed is None else self.leg_speed)

    @classmethod
    def from_dict(cls, table: dict[str, Any], source: str | None = None) -> GaitParams:
        v.known_keys(table, set(cls.__dataclass_fields__), "gait", source)
        try:
            return cls(**table)
        except v.ConfigError as e:
            raise v.ConfigError(f"{source}: {e}" if source else str(e)) from None

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if getattr(self, k) is not None}


# ----------------------------------------------------------------------------- Eq. (17)
def forward_direction(leg_directions: Any, orientation: Any, heading: Any) -> NDArray[np.float64]:
    """Eq. (17): each leg's unit direction r_n = (i, j, k) in the forward-direction frame.

    Args:
        leg_directions: (N, 3) body-frame unit leg directions.
        orientation: (4,) or (B, 4) unit quaternion(s) (w, x, y, z), body -> world.
        heading: scalar or (B,) heading psi [rad] from world x towards world y.
    Returns:
        (N, 3), or (B, N, 3) for a batch: columns i (along the heading), j (left), k (up).
    """
    d = np.asarray(leg_directions, dtype=np.float64)
    q = np.asarray(orientation, dtype=np.float64)
    batch = q.ndim == 2
    q2 = q.reshape(-1, 4)
    psi = np.broadcast_to(np.asarray(heading, dtype=np.float64).reshape(-1), (q2.shape[0],))
    r = quat_to_matrix(q2)
    # Written out (not einsum) so that the sums run in the same order as in gait.hpp: bit-identical.
    dw = (
        r[:, None, :, 0] * d[None, :, 0, None]
        + r[:, None, :, 1] * d[None, :, 1, None]
        + r[:, None, :, 2] * d[None, :, 2, None]
    )
    c = np.cos(psi)[:, None]
    s = np.sin(psi)[:, None]
    out = np.empty_like(dw)
    out[..., 0] = c * dw[..., 0] + s * dw[..., 1]
    out[..., 1] = -s * dw[..., 0] + c * dw[..., 1]
    out[..., 2] = dw[..., 2]
    return out if batch else out[0]


# ----------------------------------------------------------------------------- Eq. (19)
def region(r: Any, alpha: float, beta: float) -> NDArray[np.int64]:
    """The region 1-4 of Eq. (19) (numbering in the module docstring) for directions r (..., 3)."""
    r = np.asarray(r, dtype=np.float64)
    i, j, k = r[..., 0], r[..., 1], r[..., 2]
    ca = math.cos(alpha)
    steep = (k < 0.0) & (i * i + j * j < ca * ca)
    push = i <= -math.cos(beta)
    return np.where(steep, np.where(push, 2, 1), np.where(i > 0.0, 4, 3)).astype(np.int64)


def region_speeds(r: Any, alpha: float, beta: float, speed: float) -> NDArray[np.float64]:
    """Eq. (19): leg speeds [m/s] (+speed extend / -speed retract) for directions r (..., 3)."""
    reg = region(r, alpha, beta)
    return np.where((reg == 2) | (reg == 4), speed, -speed).astype(np.float64)


def pattern_bits(speeds: Any) -> NDArray[np.int64]:
    """The extend bits of legs 0-31 of each row of ``speeds`` (..., N): bit n = leg n extends (> 0); the
    law's diagnostic ``GaitState.pattern``, as gait.hpp computes it."""
    s = np.asarray(speeds)[..., :32] > 0
    return np.sum(np.where(s, np.left_shift(1, np.arange(s.shape[-1], dtype=np.int64)), 0), axis=-1)


def pattern_hash(speeds: Any) -> NDArray[np.int64]:
    """32-bit FNV-1a hash of the sign pattern (1 = extend) of each row of ``speeds`` (..., N).

    (The pattern watchdog of an earlier law compared consecutive hashes.) Identical to
    ``echinus::gait::pattern_hash`` in C++."""
    s = np.asarray(speeds)
    bits = (s > 0).astype(np.int64)
    h = np.full(s.shape[:-1], FNV_OFFSET, dtype=np.int64)
    for n in range(s.shape[-1]):
        h = ((h ^ bits[..., n]) * FNV_PRIME) & 0xFFFFFFFF
    return h


# ---- the law's memory: the NumPy twin of gait.hpp's State<T>

MAX_LEGS = 16  # legs watched by the dead-leg detection (gait.hpp kMaxLegs: a 16-bit mask on the AVR)


_OMNI_FIELDS: dict[str, tuple[tuple[int, ...], Any]] = {
    "q_prev": ((4,), np.float64), "drift": ((2,), np.float64), "moved": ((2,), np.float64),
    "progress": ((), np.float64), "blame": ((MAX_LEGS,), np.int64), "push": ((MAX_LEGS,), bool),
    "turn": ((2,), np.float64), "turn_rho2": ((), np.float64), "turn_time": ((), np.float64),
    "next_turn": ((3,), np.float64), "turn_ok": ((), bool), "fails": ((), np.int64), "escape": ((), bool),
    "ground": ((3,), np.float64), "trav": ((), np.float64), "ext": ((MAX_LEGS,), np.float64),
    "tside": ((), np.float64)}


@dataclass
class GaitState:
    """The law's memory (omni only), per robot in a batch: the C++ ``GaitState<T>``.

    pattern: extend bits of legs 0-31 at the last call (diagnostic); still_time: time since the robot last
    rolled ``still_distance`` [s]; kick_time: time left in the current kick [s]; sign: side of the last
    kick (+1 before any); q_prev: (B, 4) attitude of the previous call (zeros before any: the first
    call adds nothing); drift: (B, 2) estimated sideways displacement from the heading line, as a
    world-horizontal vector; moved: (B, 2) rolling displacement since still_time was last reset;
    progress: (B,) rolled distance along the heading since the last kick (1 before any, so that the first
    kick's side comes from the drift); fails: (B,) stalls in a row after which the robot had rolled less
    than escape_gain along the heading; escape: (B,) the running kick is an escape; ground: (B, 3) the
    traverse's low-passed ground normal (world, not normalised); trav: (B,) the traverse's heading offset
    from the commanded heading [rad]; ext: (B, 16) the traverse's leg length estimates above leg_length_min
    [m]; tside: (B,) the traverse's side (+1 left of the fall line, -1 right; +1 before any). Distances in
    centre heights."""

    pattern: NDArray[np.int64]
    still_time: NDArray[np.float64]
    kick_time: NDArray[np.float64]
    sign: NDArray[np.float64]
    q_prev: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    drift: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    moved: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    progress: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    blame: NDArray[np.int64] = field(default_factory=lambda: np.zeros((0, MAX_LEGS), dtype=np.int64))
    push: NDArray[np.bool_] = field(default_factory=lambda: np.zeros((0, MAX_LEGS), dtype=bool))
    turn: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    turn_rho2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    turn_time: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    next_turn: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    turn_ok: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    fails: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    escape: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    ground: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    trav: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    ext: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, MAX_LEGS)))
    tside: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:  # omitted omni fields get their reset values (progress, tside: 1)
        b = np.shape(self.pattern)[0]
        for name, (shape, dtype) in _OMNI_FIELDS.items():
            if len(getattr(self, name)) != b:
                setattr(self, name, (np.ones if name in ("progress", "tside") else np.zeros)((b, *shape), dtype=dtype))

    @classmethod
    def zeros(cls, batch: int = 1) -> GaitState:
        return cls(pattern=np.zeros(batch, dtype=np.int64), still_time=np.zeros(batch), kick_time=np.zeros(batch),
                   sign=np.ones(batch))

    def on_stall(self, rows: Any, kick_duration: float) -> None:
        """A stall seen by any watchdog (gait.hpp on_stall; ``rows``: a mask of the robots that stalled):
        the legs pushing at the last call get one more stall of blame (up to 255); where only legs held
        dead were pushing, the re-planned frame starts for kick_duration [s]."""
        r = np.asarray(rows, dtype=bool).reshape(-1)
        hit = self.push & r[:, None] & (self.blame < 255)
        self.blame = np.where(hit, self.blame + 1, self.blame)
        go = r & self.turn_ok
        self.turn = np.where(go[:, None], self.next_turn[:, :2], self.turn)
        self.turn_rho2 = np.where(go, self.next_turn[:, 2], self.turn_rho2)
        self.turn_time = np.where(go, kick_duration, self.turn_time)

    def kick_length(self, rows: Any, p: Any, kick_duration: float) -> NDArray[np.float64]:
        """The length [s] of the kick a stall starts now in ``rows`` (gait.hpp kick_length), called before
        progress restarts: with the escape on (p.escape_kicks > 0) a stall after which the robot rolled
        less than p.escape_gain along the heading is one more failure, and from the escape_kicks-th
        failure in a row on the kick is an escape (p.escape_duration, at p.escape_angle_deg)."""
        r = np.asarray(rows, dtype=bool).reshape(-1)
        if p.escape_kicks == 0:
            return np.full(r.shape, kick_duration)
        f = np.where(self.progress >= p.escape_gain, 0, np.minimum(self.fails + 1, 255))
        self.fails = np.where(r, f, self.fails)
        self.escape = np.where(r, self.fails >= p.escape_kicks, self.escape)
        return np.where(self.escape, p.escape_duration, kick_duration)


# ---- the steps of omni, operation for operation as gait.hpp

def law_frame(leg_directions: Any, q: NDArray[np.float64], fx: NDArray[np.float64],
              fy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """What the law evaluates of Eq. 17, as gait.hpp does: R(q) (B, 3, 3) and each leg's i and k (B, N),
    i through the row fx R_0 + fy R_1 (fx, fy = cos, sin of the heading: the i row of H^T R) and k
    through the last row of R(q): 6 multiplies a leg."""
    d = np.asarray(leg_directions, dtype=np.float64)
    m = quat_to_matrix(q)
    e = fx[:, None] * m[:, 0, :] + fy[:, None] * m[:, 1, :]
    i = e[:, None, 0] * d[None, :, 0] + e[:, None, 1] * d[None, :, 1] + e[:, None, 2] * d[None, :, 2]
    k = m[:, None, 2, 0] * d[None, :, 0] + m[:, None, 2, 1] * d[None, :, 1] + m[:, None, 2, 2] * d[None, :, 2]
    return m, i, k


def arm_replan(leg_directions: Any, m: NDArray[np.float64], c: NDArray[np.float64], s: NDArray[np.float64],
               i: NDArray[np.float64], steep: NDArray[np.bool_], push: NDArray[np.bool_],
               turning: NDArray[np.bool_], st: Any, p: Any) -> None:
    """Omni step 4 (gait.hpp), armed when no re-plan runs: ``turn_ok`` where only legs held dead push;
    then ``next_turn`` = the frame whose rear is the most rear healthy steep leg (the pivot, (i, j) =
    (pi, pj) at the heading): x' = -(pi, pj) / rho as a world-horizontal vector times rho, and rho^2.
    A stall starts it (``GaitState.on_stall``)."""
    d = np.asarray(leg_directions, dtype=np.float64)
    nw = push.shape[1]
    dead = st.blame[:, :nw] >= p.dead_stalls
    st_w, i_w = steep[:, :nw], i[:, :nw]
    dead_push = np.any(dead & push, axis=1)
    live_push = np.any(~dead & push, axis=1)
    cand = ~dead & st_w
    any_cand = np.any(cand, axis=1)
    pivot = np.argmin(np.where(cand, i_w, np.inf), axis=1)
    st.turn_ok = ~turning & dead_push & ~live_push & any_cand
    b = np.arange(len(c))
    pi = i_w[b, pivot]
    dp = d[pivot]
    pj = ((-s * m[:, 0, 0] + c * m[:, 1, 0]) * dp[:, 0] + (-s * m[:, 0, 1] + c * m[:, 1, 1]) * dp[:, 1]
          + (-s * m[:, 0, 2] + c * m[:, 1, 2]) * dp[:, 2])
    new = np.stack([c * -pi + -s * -pj, s * -pi + c * -pj, pi * pi + pj * pj], axis=1)
    st.next_turn = np.where(st.turn_ok[:, None], new, st.next_turn)


def traverse(state: Any, p: Any, spec: RobotSpec, q: NDArray[np.float64], psi: NDArray[np.float64],
             dt: float) -> NDArray[np.float64]:
    """Omni step 0 (gait.hpp traverse, p.traverse_grade_deg > 0, at most MAX_LEGS legs): updates
    ``state.ground`` (the plane through the three lowest estimated feet, low-passed) and ``state.trav``;
    returns the heading the law steers from, psi + trav (B,)."""
    d = np.asarray(spec.leg_directions, dtype=np.float64)
    n = d.shape[0]
    m = quat_to_matrix(q)
    b = np.arange(q.shape[0])
    L = spec.leg_length_min + state.ext[:, :n]
    z = L * (m[:, None, 2, 0] * d[None, :, 0] + m[:, None, 2, 1] * d[None, :, 1] + m[:, None, 2, 2] * d[None, :, 2])
    if d.shape[0] >= 3:
        lo = np.argsort(z, axis=1, kind="stable")[:, :3]  # strictly lower first, ties by index (gait.hpp)
        f = []
        for e in range(3):
            de, Le = d[lo[:, e]], L[b, lo[:, e]]
            f.append((Le * (m[:, 0, 0] * de[:, 0] + m[:, 0, 1] * de[:, 1] + m[:, 0, 2] * de[:, 2]),
                      Le * (m[:, 1, 0] * de[:, 0] + m[:, 1, 1] * de[:, 1] + m[:, 1, 2] * de[:, 2]), z[b, lo[:, e]]))
        u0, u1, u2 = f[1][0] - f[0][0], f[1][1] - f[0][1], f[1][2] - f[0][2]
        w0, w1, w2 = f[2][0] - f[0][0], f[2][1] - f[0][1], f[2][2] - f[0][2]
        nv = np.stack([u1 * w2 - u2 * w1, u2 * w0 - u0 * w2, u0 * w1 - u1 * w0], axis=1)
        nv = np.where(nv[:, 2:3] < 0.0, -nv, nv)
        k = dt / p.traverse_filter
        k = 1.0 if k > 1.0 else k
        state.ground = state.ground + k * (nv - state.ground)
    gx, gy, gz = state.ground[:, 0], state.ground[:, 1], state.ground[:, 2]
    h = psi + state.trav
    c, s = np.cos(h), np.sin(h)
    g = math.radians(p.traverse_grade_deg)
    lim = math.sin(g) / math.cos(g) * gz
    turn = math.radians(p.traverse_rate_deg) * dt
    t = state.trav
    steep = -(c * gx + s * gy) > lim
    # a new traverse (trav = 0) takes the nearer side: right when uphill is to the left of the heading
    side = np.where(steep & (t == 0.0), np.where(s * gx - c * gy > 0.0, -1.0, 1.0), state.tside)
    away = np.where(side > 0.0, t + turn, t - turn)
    back = np.where(t > 0.0, np.where(t - turn > 0.0, t - turn, 0.0),
                    np.where(t < 0.0, np.where(t + turn < 0.0, t + turn, 0.0), t))
    state.trav = np.where(steep, away, back)
    sw = math.radians(p.traverse_switch_deg)
    state.tside = np.where(np.where(side > 0.0, state.trav > sw, state.trav < -sw), -side, side)  # switchback
    return psi + state.trav


def rolling_odometry(state: Any, q: NDArray[np.float64], c: NDArray[np.float64],
                     s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Omni step 1: the rotation between ``state.q_prev`` and ``q`` (B, 4) as a rolling move (heading
    cos, sin = c, s); updates drift (projected on the heading's left axis), moved, progress and q_prev.
    Returns the sideways drift [centre heights, left of the heading +] per robot."""
    w1, x1, y1, z1 = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    p = state.q_prev
    w0, x0, y0, z0 = p[:, 0], p[:, 1], p[:, 2], p[:, 3]
    # dq = q (x) conj(q_prev): the world-frame rotation since the previous call (w and x, y only)
    dw = w1 * w0 + x1 * x0 + y1 * y0 + z1 * z0
    dx = -w1 * x0 + x1 * w0 - y1 * z0 + z1 * y0
    dy = -w1 * y0 + x1 * z0 + y1 * w0 - z1 * x0
    t = np.where(dw < 0.0, -2.0, 2.0)
    ax = t * dx  # rotation angle about world x [rad]
    ay = t * dy  # about world y
    # rolling on the ground: the centre moves by h * (a_y, -a_x)
    lat = (-s * state.drift[:, 0] + c * state.drift[:, 1]) + -(c * ax + s * ay)
    state.drift = np.stack([-s * lat, c * lat], axis=1)
    state.moved = np.stack([state.moved[:, 0] + ay, state.moved[:, 1] - ax], axis=1)
    state.progress = state.progress + (-s * ax + c * ay)
    state.q_prev = q.copy()
    return lat


@dataclass
class Gait:
    """The gait law as a controller component: ``speeds = gait(orientation, heading, dt)``.

    Works on one robot (orientation (4,), heading scalar) or a batch (orientation (B, 4), heading (B,)).
    ``dt`` [s] is the time since the previous call (the control period); it drives the watchdog.
    """

    spec: RobotSpec
    params: GaitParams = field(default_factory=GaitParams)
    batch: int = 1
    state: GaitState = field(init=False)

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.state = GaitState.zeros(self.batch)

    def __call__(self, orientation: Any, heading: Any, dt: float) -> NDArray[np.float64]:
        q = np.asarray(orientation, dtype=np.float64)
        single = q.ndim == 1
        q2 = q.reshape(-1, 4)
        if q2.shape[0] != self.batch:
            raise v.ConfigError(f"orientation has {q2.shape[0]} rows; the gait was built for batch = {self.batch}")
        dt = v.nonneg(dt, "dt", unit="s")
        psi = np.broadcast_to(np.asarray(heading, dtype=np.float64).reshape(-1), (self.batch,)).copy()
        p = self.params
        st = self.state
        omni = p.law == "omni"
        trav = omni and p.traverse_grade_deg > 0.0 and self.spec.n_legs <= MAX_LEGS
        if trav:
            psi = traverse(st, p, self.spec, q2, psi, dt)
        if omni:
            lat = rolling_odometry(st, q2, np.cos(psi), np.sin(psi))
            m = math.radians(p.steer_max_deg)
            corr = -p.drift_gain * lat
            corr = np.where(corr < -m, -m, np.where(corr > m, m, corr))
            h = psi + corr
            ang = np.where(st.escape, math.radians(p.escape_angle_deg), math.radians(p.kick_angle_deg))
            psi = np.where(st.kick_time > 0.0, h + st.sign * ang, h)
        watch = omni and p.dead_stalls > 0
        turning = (st.turn_time > 0.0) if watch else np.zeros(self.batch, dtype=bool)
        c, s = np.cos(psi), np.sin(psi)
        # the re-planned frame while one runs (step 4): its x axis times rho, the rear test scaled by rho
        fx, fy = np.where(turning, st.turn[:, 0], c), np.where(turning, st.turn[:, 1], s)
        # step 5: an escape's first escape_retract seconds retract every leg: the row 0 gives every leg i = 0,
        # which fails both extend tests (i <= -cos(beta) < 0, i > 0; i'^2 >= cb2 > 0 while turning)
        back = st.escape & (st.kick_time > p.escape_duration - p.escape_retract)
        fx, fy = np.where(back, 0.0, fx), np.where(back, 0.0, fy)
        rot, i, k = law_frame(self.spec.leg_directions, q2, fx, fy)
        steep = k < -math.sin(p.alpha)  # = Eq. 19's i^2 + j^2 < cos^2(alpha) for a unit r (gait.hpp)
        cb = math.cos(p.beta)
        cb2 = np.where(turning, cb * cb * st.turn_rho2, 0.0)[:, None]
        rear = np.where(turning[:, None], (i <= 0.0) & (i * i >= cb2), i <= -cb)
        extend = np.where(steep, rear, i > 0.0)  # regions 2 and 4
        v0 = p.speed(self.spec)
        out = np.where(extend, v0, -v0).astype(np.float64)
        nw = min(out.shape[1], MAX_LEGS)
        if watch:
            push = (steep & extend)[:, :nw]
            arm_replan(self.spec.leg_directions, rot, c, s, i, steep, push, turning, st, p)
        if trav:  # the traverse's length estimate: this call's commands integrated, clipped to the stroke
            e = st.ext[:, :out.shape[1]] + out * dt
            top = self.spec.leg_length_max - self.spec.leg_length_min
            st.ext[:, :out.shape[1]] = np.where(e < 0.0, 0.0, np.where(e > top, top, e))
        if omni:
            st.pattern = pattern_bits(out)
            d = p.still_distance
            moving = st.moved[:, 0] * st.moved[:, 0] + st.moved[:, 1] * st.moved[:, 1] > d * d
            st.moved = np.where(moving[:, None], 0.0, st.moved)
            st.still_time = np.where(moving, 0.0, st.still_time + dt)
            st.kick_time = np.maximum(st.kick_time - dt, 0.0)
            if watch:
                st.turn_time = np.where(moving, 0.0, st.turn_time)  # a roll ends a re-plan
            st.turn_time = np.maximum(st.turn_time - dt, 0.0)
            fire = (st.still_time >= p.stall_time) & (st.kick_time <= 0.0)
            # side of the kick: the other side if the last kick did not get the robot rolling along the
            # heading, else towards the heading line, else (no drift at all) alternate
            side = np.where(lat > 0.0, -1.0, np.where(lat < 0.0, 1.0, -st.sign))
            side = np.where(st.progress < d, -st.sign, side)
            st.sign = np.where(fire, side, st.sign)
            st.kick_time = np.where(fire, st.kick_length(fire, p, p.kick_duration), st.kick_time)
            st.progress = np.where(fire, 0.0, st.progress)
            st.still_time = np.where(fire, 0.0, st.still_time)
            st.push = np.zeros((self.batch, MAX_LEGS), dtype=bool)
            if watch:  # a roll clears the pushers (not a leg held dead); a stall blames them
                st.push[:, :nw] = push
                b = st.blame
                st.blame = np.where(moving[:, None] & st.push & (b < p.dead_stalls), 0, b)
                st.on_stall(fire, p.kick_duration)
        return out[0] if single else out


# ----------------------------------------------------------------------------- evaluation
def random_quaternions(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """n uniformly distributed unit quaternions (normalised 4-D Gaussians), w >= 0."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q * np.where(q[:, :1] < 0, -1.0, 1.0)
