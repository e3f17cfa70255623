"""Drives the compiled closed loop (cpp/include/echinus/engine.hpp) from Python: builds one ``_core.Loop``
per run, feeds it the random draws (IMU errors in chunks, camera dropout and noise for the whole run),
services its stops (more IMU draws, an obstacle appearing, a Python ``disturbance`` callback) and runs
many loops at once on threads (``run_many``).

Plants: an echinus ``World`` (``SimPlant``) runs entirely in C++ with the GIL released; any other plant
(MuJoCo) sits behind the C++ ``Plant`` interface through ``PlantAdapter``; a ``drive`` object (the SIL
firmware, echinus.hw.sil) replaces the gait law behind the C++ ``Drive`` interface.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import ClosedLoopController, core_gait_params
from echinus.control.events import LEG_FAULT, OUTCOMES, PAUSE, Events
from echinus.control.sensors import SensorConfig
from echinus.sim.faults import IMU_FAILSAFE, Faults
from echinus.sim.plants import _Adapter as PlantAdapter
from echinus.util import validation as v

CHUNK = 2048  # IMU samples drawn per refill [ticks]
# Which per-tick records a run keeps: "all", or "score" (time and position, all that scoring, the
# trajectory figures and the push's position read): a trial that is only scored does not write ~36
# doubles a tick it never reads. The engine computes every tick alike either way (records only copy).
RECORDS = {"all": ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera", "yaw"),
           "score": ("time", "position")}
STOP_FINISHED, STOP_IMU, STOP_PAUSED, STOP_CAMERA = 0, 1, 2, 3


def tick_steps(sensors: SensorConfig, dt: float) -> tuple[float, int]:
    """(tick [s], plant steps per tick): the IMU period must be a whole number of steps."""
    tick = 1.0 / sensors.imu_rate
    steps = int(round(tick / dt))
    if steps < 1 or abs(steps * dt - tick) > 1e-9:
        raise v.ConfigError(f"imu_rate = {sensors.imu_rate:g} Hz: its period must be a whole number of steps of "
                            f"dt = {dt:g} s")
    return tick, steps


def build_sensors(sensors: SensorConfig, seed: int, faults: Faults | None) -> tuple[Any, Any]:
    """The run's IMU and camera with the faults' yaw misalignment and camera blackouts in them."""
    imu, camera = sensors.build(seed)
    if faults is not None:
        imu.yaw_offset = faults.yaw_offset
        camera.blackouts = tuple(faults.camera_windows())
    return imu, camera


def fault_schedule(events: Events | None, faults: Faults | None, plant: Any,
                   timeout: float) -> list[tuple[float, int, Any, Any, Any]]:
    """The events' schedule with the leg faults' switchings merged in (stable: same-time order kept)."""
    out = events.schedule() if events is not None else []
    if faults is None or not faults.legs:
        return out
    z = np.zeros(3)
    fl = float(plant.robot.force_limit)
    out += [(t, LEG_FAULT, np.array([float(leg), f, lim]), z, None)
            for t, leg, f, lim in faults.leg_events(fl, timeout)]
    return sorted(out, key=lambda e: e[0])


def obstacle_array(obstacles: list[Any]) -> NDArray[np.float64]:
    rows = [[*o.bounding()[0], o.bounding()[1]] for o in obstacles]
    return np.ascontiguousarray(np.asarray(rows, dtype=np.float64).reshape(-1, 3))


class LoopRun:
    """One closed-loop run on the engine; ``rec`` holds the per-tick records (n_max rows)."""

    def __init__(self, plant: Any, controller: ClosedLoopController, sensors: SensorConfig, timeout: float,
                 seed: int, events: Events | None = None, drive: Any = None, disturbance: Any = None,
                 faults: Faults | None = None, records: str = "all") -> None:
        if records not in RECORDS:
            raise v.ConfigError(f"records = {records!r} is unknown; allowed: {', '.join(RECORDS)}")
        if controller.dead_leg_on:
            raise v.ConfigError("dead_leg.enabled = true runs on the host only (echinus.control.dead_leg): "
                                "run_closed_loop(..., fast=False), not the compiled loop")
        self.plant, self.ctl, self.drive, self.disturbance = plant, controller, drive, disturbance
        self.tick, self.steps = tick_steps(sensors, plant.dt)
        if faults is not None:
            faults.check(controller.spec.n_legs, "sil" if drive is not None else getattr(plant, "kind", ""))
        if drive is not None and controller.yaw_align.enabled and not callable(getattr(drive, "align", None)):
            raise v.ConfigError(f"yaw_align.enabled = true with a drive ({type(drive).__name__}) that has no "
                                "align(yaw) to apply the estimate; give the drive one (hw.sil.SilDrive sends "
                                "YAW_ALIGN) or set yaw_align.enabled = false")
        self.imu, camera = build_sensors(sensors, seed, faults)
        spec = controller.spec
        self.n_max = n_max = int(math.ceil(timeout / self.tick))
        n = spec.n_legs
        tr = controller.tracker
        # the heading before any camera frame: along the path's start (ClosedLoopController.reset)
        self.loop = lp = _core.Loop(n, self.tick, self.steps, self.steps * plant.dt, n_max, controller.heading)
        lp.set_route(*tr.path.arrays(), float(tr.progress))
        lp.set_obstacles(obstacle_array(tr.obstacles))
        lp.set_tracker(tr.lookahead, float(tr.window or 0.0), tr.goal_tolerance, float(tr.clearance or 0.0))
        lost, noise = camera.draws(int(math.floor(n_max * self.tick * camera.rate)) + 2)
        lp.set_camera(camera.rate, camera.latency, np.ascontiguousarray(lost), np.ascontiguousarray(noise))
        lp.set_yaw_align(*controller.yaw_align.core_args(spec.rest_height()))  # after set_camera (its latency)
        g = controller.gait
        stuck = events.stuck_time if events is not None and events.stuck_time is not None else -1.0
        lp.set_controller(math.radians(controller.heading_deadband_deg), controller.stall_distance,
                          controller.stall_smoothing, g.stall_time, g.law == "omni", g.kick_duration, stuck,
                          events.stuck_progress if events is not None else 0.05)
        if controller.detour.enabled:
            lp.set_detour(*controller.detour.core_args())
        if controller.pile_move.enabled:
            lp.set_pile_move(np.ascontiguousarray(spec.leg_directions),
                             *controller.pile_move.core_args(controller.pile_move_speed))
        self.schedule = fault_schedule(events, faults, plant, timeout)
        if faults is not None and faults.imu_windows():
            w = faults.imu_windows()
            lp.set_imu_faults(np.array([x[0] for x in w]), np.array([x[1] for x in w]), [x[2] for x in w],
                              IMU_FAILSAFE)
        if self.schedule:
            lp.set_events(np.array([e[0] for e in self.schedule], dtype=np.float64), [e[1] for e in self.schedule],
                          np.ascontiguousarray([e[2] for e in self.schedule], dtype=np.float64),
                          np.ascontiguousarray([e[3] for e in self.schedule], dtype=np.float64))
        lp.set_gait(core_gait_params(g, spec), np.ascontiguousarray(spec.leg_directions))
        if controller.policy is not None:  # the learned policy drives (docs/learning.md)
            if drive is not None:
                raise v.ConfigError("a learned policy and a drive (the SIL firmware) cannot both drive the loop")
            from echinus.control.policy import core_policy_params

            lp.set_policy(core_policy_params(controller.policy, spec), np.ascontiguousarray(spec.leg_directions))
        terrain = getattr(plant, "terrain", None)
        if terrain is not None:
            lp.set_terrain(terrain._to_core())
        width: dict[str, int] = {"time": 0, "position": 3, "orientation": 4, "leg_lengths": n, "commands": n,
                                 "heading": 0, "imu": 4, "camera": 2, "yaw": 0}
        keep = RECORDS[records]
        # a record not kept has 0 rows (so that reading it by mistake fails loudly) and is not written
        self.rec = {}
        for key, cols in width.items():
            rows = n_max if key in keep else 0
            shape = (rows, cols) if cols else (rows,)
            self.rec[key] = np.full(shape, np.nan) if key == "camera" else np.empty(shape)
        r = {key: (a if key in keep else None) for key, a in self.rec.items()}
        lp.set_records(n_max, r["time"], r["position"], r["orientation"], r["leg_lengths"], r["commands"],
                       r["heading"], r["imu"], r["camera"], r["yaw"])
        lp.pause_on_camera = disturbance is not None
        self.world = getattr(plant, "_w", None) if drive is None else None
        self.target: Any = self.world if self.world is not None else (
            plant._w if hasattr(plant, "_w") else PlantAdapter(plant))
        self.outcome: str | None = None
        self.error: str | None = None

    @property
    def compiled(self) -> bool:
        """Whether the whole run stays in C++ (an echinus World and the gait law)."""
        return self.world is not None

    def service(self, stop: int) -> bool:
        """Handle a stop of the engine; False once the run is over."""
        lp = self.loop
        if stop == STOP_FINISHED:
            self.outcome = self.outcome or OUTCOMES[lp.outcome]
            return False
        if stop == STOP_IMU:
            k0 = lp.tick
            m = min(CHUNK, self.n_max - k0)
            err = self.imu.errors((k0 + np.arange(m, dtype=np.float64)) * self.tick)
            lp.set_imu(np.ascontiguousarray(err), k0)
        elif stop == STOP_PAUSED:
            tr = self.ctl.tracker
            tr.progress = lp.progress  # the engine's tracker state, then replan in Python
            event = self.schedule[int(lp.events_fired) - 1]
            assert event[1] == PAUSE
            tr.add_obstacle(event[4])
            lp.set_route(*tr.path.arrays(), float(tr.progress))
            lp.set_obstacles(obstacle_array(tr.obstacles))
        elif stop == STOP_CAMERA:
            r = self.disturbance(self.plant, lp.tick * self.tick)
            if isinstance(r, str):
                self.outcome = r
                return False
        return True

    def step(self) -> int:
        """Run the engine until its next stop (GIL released for a World with the gait law)."""
        if self.world is not None:
            return int(self.loop.run_world(self.world))
        return int(self.loop.run_python(self.target, self.drive))

    def run(self) -> None:
        while self.service(self.step()):
            pass

    def finish(self) -> dict[str, Any]:
        """Trim the records to the ticks run; sync the Python controller with the engine."""
        k = int(self.loop.tick)
        self.ctl.tracker.progress = float(self.loop.progress)
        self.ctl.heading = float(self.loop.heading)
        self.ctl.detour_state.count = int(self.loop.detours)
        self.ctl.detour_state.guarded = int(self.loop.detours_guarded)
        self.ctl.pile_move_state.count = int(self.loop.pile_moves)
        self.ctl.done = self.outcome == "reached"
        y = self.loop.yaw_estimate
        self.ctl.yaw = None if y is None else float(y)
        return {key: a[:k] for key, a in self.rec.items()}  # (0 rows for a record not kept)


def run_many(runs: list[LoopRun], threads: int = 0) -> None:
    """Run every loop to its end: compiled ones together on ``threads`` threads (0 = all cores), each
    until its next stop, with the stops serviced here in between; the others one after another."""
    active = [r for r in runs if r.compiled]
    for r in runs:
        if not r.compiled:
            r.run()
    while active:
        stops, errors = _core.run_loops([r.loop for r in active], [r.world for r in active], int(threads))
        nxt = []
        for r, s, e in zip(active, stops, errors, strict=True):
            if s < 0:
                r.error = e
                r.outcome = "diverged"
            elif r.service(int(s)):
                nxt.append(r)
        active = nxt
