"""The controller of Fig. 7 on sensor readings only: the tracker (Fig. 6), a heading deadband, a camera
progress watchdog and the gait law. This Python class is the readable reference; the compiled loop
(cpp/include/echinus/engine.hpp) does the same operations in the same order and is tested bit-equal
against it (``run_closed_loop(..., fast=False)``).
"""

# Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
# Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.detour import Detour, DetourParams, ground_rise
from echinus.control.gait import MAX_LEGS, Gait, GaitParams
from echinus.control.pile_move import PileMove, PileMoveParams
from echinus.control.routes import Route
from echinus.control.sensors import Reading
from echinus.control.tracker import Tracker
from echinus.control.yaw_align import YawAlignParams
from echinus.model.robot import RobotSpec
from echinus.util import validation as v

OUTCOMES = ("reached", "timeout", "fell")


def default_timeout(path: Route) -> float:
    """[s] How long a run along ``path`` may take: 3 x its length at 1 cm/s, at least a minute."""
    return max(60.0, 3.0 * path.length / 0.01)


def core_gait_params(params: GaitParams, spec: RobotSpec) -> Any:
    """The C++ ``gait::Params<double>`` for these parameters."""
    law = _core.GaitLaw.omni if params.law == "omni" else _core.GaitLaw.paper
    return _core.GaitParams(params.alpha, params.beta, params.speed(spec), params.stall_time, params.kick_duration,
                            math.radians(params.kick_angle_deg), law, params.drift_gain,
                            math.radians(params.steer_max_deg), params.still_distance, params.dead_stalls,
                            params.escape_kicks, params.escape_gain, math.radians(params.escape_angle_deg),
                            params.escape_duration, params.escape_retract, math.radians(params.traverse_grade_deg),
                            math.radians(params.traverse_rate_deg), math.radians(params.traverse_switch_deg),
                            params.traverse_filter, spec.leg_length_min, spec.leg_length_max)


@dataclass
class ClosedLoopController:
    """Tracker (Fig. 6) + gait law (Eq. 17-19) on sensor readings only. Callable at sensor rate:
    ``on_camera(reading)`` replans the heading; ``on_imu(reading, dt)`` returns the leg speeds."""

    spec: RobotSpec
    path: Route
    gait: GaitParams = field(default_factory=GaitParams)
    lookahead: float | None = None
    obstacles: list[Any] = field(default_factory=list)
    heading_deadband_deg: float = 3.0
    stall_distance: float = 0.03  # [m] smoothed camera motion below this for gait.stall_time = stalled
    stall_smoothing: float = 0.5  # [s] time constant of the camera position average the watchdog uses
    yaw_align: YawAlignParams = field(default_factory=YawAlignParams)  # the IMU-to-camera yaw estimator
    policy: Any = None  # a learned PolicyParams (echinus.control.policy) in place of the law; its law = gait
    detour: DetourParams = field(default_factory=DetourParams)  # the pile detour (echinus.control.detour); off
    pile_move: PileMoveParams = field(default_factory=PileMoveParams)  # the pile move (echinus.control.pile_move); off
    dead_leg: Any = None  # echinus.control.dead_leg.DeadLegParams: the host-side dead-leg controller (None = off)
    tracker: Tracker = field(init=False)
    law: Any = field(init=False)  # Gait, or PolicyLaw with a policy
    heading: float = field(init=False, default=0.0)
    done: bool = field(init=False, default=False)
    last_command: Any = field(init=False, default=None)
    yaw: float | None = field(init=False, default=None)  # [rad] the yaw alignment's estimate the law applies

    def __post_init__(self) -> None:
        look = self.spec.radius if self.lookahead is None else self.lookahead
        # Obstacles are passed by the robot's full reach (legs out) plus the half lookahead by which the
        # circle rule cuts inside a curve, so no leg touches them.
        self.tracker = Tracker(self.path, lookahead=look, obstacles=list(self.obstacles),
                               clearance=self.spec.leg_length_max + 0.5 * look)
        if self.policy is not None:
            from echinus.control.policy import PolicyLaw

            self.gait = self.policy.gait
            self.law = PolicyLaw(self.spec, self.policy)
        else:
            self.law = Gait(self.spec, self.gait)
        if self.dead_leg is not None and self.dead_leg.enabled:
            from echinus.control.dead_leg import DeadLegLaw

            self.law = DeadLegLaw(self.law, self.spec, self.dead_leg, self.path.end)
        self.heading = float(math.atan2(*self.path.tangent_at(0.0)[::-1]))
        self._mode = ""
        self._route: float | None = None
        v.in_range(self.heading_deadband_deg, "heading_deadband_deg", 0.0, 45.0, unit="deg")
        v.positive(self.stall_distance, "stall_distance", unit="m")
        v.positive(self.stall_smoothing, "stall_smoothing", unit="s")
        self.kick_request = False
        g = self.gait
        if self.detour.guarded and self.policy is None and not (
                g.law == "omni" and g.traverse_grade_deg > 0.0 and self.spec.n_legs <= MAX_LEGS):
            raise v.ConfigError(f"detour.slope = {self.detour.slope:g} deg: the slope guard reads the controller's "
                                "ground estimate, which the law keeps only with its traverse on (gait "
                                "traverse_grade_deg > 0, law 'omni'); run a policy, turn the traverse on or remove "
                                "detour.slope")
        self.detour_state = Detour(self.detour)
        self.pile_move_state = PileMove(self.pile_move, self.spec.leg_directions, self.pile_move_speed)
        self._anchor: tuple[float, NDArray[np.float64]] | None = None
        self._smooth: tuple[float, NDArray[np.float64]] | None = None

    def reset(self) -> None:
        self.tracker.reset()
        self.detour_state.reset()
        self.pile_move_state.reset()
        self.law.reset()
        self.done = False
        self._mode = ""
        self.kick_request = False
        self._anchor = None
        self._smooth = None
        self.yaw = None
        self._route = None
        self.heading = float(math.atan2(*self.path.tangent_at(0.0)[::-1]))
        if self.dead_leg_on:
            self.law.yaw = 0.0

    @property
    def detours(self) -> int:
        """How many pile detours this run has started."""
        return self.detour_state.count

    @property
    def pile_moves(self) -> int:
        """How many pile moves this run has started."""
        return self.pile_move_state.count

    @property
    def pile_move_speed(self) -> float:
        """[m/s] The pile move's leg speed: the law's."""
        return float(self.gait.speed(self.spec))

    def align(self, yaw: float) -> None:
        """The yaw alignment's new estimate [rad] of the IMU's yaw off the camera frame: from now on the
        law runs at the heading + yaw on the raw attitude, as the firmware after a YAW_ALIGN frame."""
        self.yaw = float(yaw)
        if self.dead_leg_on:
            self.law.yaw = self.yaw

    @property
    def dead_leg_on(self) -> bool:
        """The dead-leg controller wraps the law (echinus.control.dead_leg; host side, the Python loop only)."""
        return self.dead_leg is not None and bool(self.dead_leg.enabled)

    def on_camera(self, reading: Reading) -> None:
        cmd = self.tracker.update(reading.value)
        self.last_command = cmd
        heading, mode = cmd.heading, cmd.mode
        if not cmd.done:  # the pile detour replaces the heading only; the progress stays the route's
            rise = self._rise() if self.detour.guarded else (0.0, 0.0)
            h = self.detour_state.update(self.tracker.path, self.tracker.progress, reading.time, reading.value,
                                         rise)
            if h is not None:
                heading, mode = h, "detour"
            self.pile_move_state.update(self.tracker.path, self.tracker.progress, reading.time, reading.value)
        if self.dead_leg_on:
            self.law.camera(reading.value)
        tg = self.tracker.path.tangent_at(self.tracker.progress)  # the policy's route turn signal
        self._route = float(math.atan2(tg[1], tg[0]))
        # A deadband keeps camera noise (a few mm -> ~1 deg at the lookahead) from flickering the
        # heading: flicker toggles the legs near a region boundary and hides a stall from the law's
        # watchdog (docs/control.md).
        turn = math.remainder(heading - self.heading, 2 * math.pi)
        if abs(turn) > math.radians(self.heading_deadband_deg) or mode != self._mode:
            self.heading = heading
        self._mode = mode
        self.done = cmd.done
        # Progress watchdog: the law's own watchdog sees only its command pattern, which sensor noise
        # can keep changing at a dead point; the camera shows directly that the robot is not moving.
        raw = np.asarray(reading.value, dtype=np.float64)
        if self._smooth is None:
            self._smooth = (reading.time, raw)
        else:
            a = 1.0 - math.exp(-(reading.time - self._smooth[0]) / self.stall_smoothing)
            self._smooth = (reading.time, self._smooth[1] + a * (raw - self._smooth[1]))
        p = self._smooth[1]
        dp = p - self._anchor[1] if self._anchor is not None else p
        if self._anchor is None or math.sqrt(dp[0] * dp[0] + dp[1] * dp[1]) > self.stall_distance:
            self._anchor = (reading.time, p)
        elif reading.time - self._anchor[0] >= self.gait.stall_time and self.gait.law == "omni":
            self.kick_request = True
            self._anchor = (reading.time, p)

    def _rise(self) -> tuple[float, float]:
        """The ground's rise by the controller's own estimate (engine.hpp Drive::ground): the policy's slope
        signals of its last call (along, left of its heading), or the law's traverse ground normal (world)."""
        law = self.law.inner if self.dead_leg_on else self.law
        if self.policy is not None:
            return (float(law.slope[0]), float(law.slope[1]))
        n = law.state.ground[0]
        return ground_rise((float(n[0]), float(n[1]), float(n[2])))

    def on_imu(self, reading: Reading, dt: float) -> NDArray[np.float64]:
        heading = self.heading if self.yaw is None else self.heading + self.yaw
        u = self.pile_move_state.command(reading.value, heading, dt)
        if u is not None:  # a pile move (engine.hpp: the law is not called)
            return u
        if self._route is not None and self.policy is not None:  # loop::PolicyDrive::tick: the camera's frame
            self.law.route(self._route, self._route if self.yaw is None else self._route + self.yaw)
        return np.asarray(self.law(reading.value, heading, dt))
