"""The closed loop of Fig. 7 in Python: the readable reference of the compiled loop.

``run_reference`` calls ``ClosedLoopController`` at every IMU tick on any plant, in exactly the order of
``loop::Engine::run`` (events, camera -> tracker / watchdogs, IMU -> yaw alignment -> law -> plant steps,
record, fell rule), with the same random draws; tests/test_control.py checks that both give bit-equal
records.

C++ twin: cpp/include/echinus/engine.hpp (the compiled loop, Engine::run, bit-equal).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController
from echinus.control.events import Events, fire
from echinus.control.gait import GaitParams
from echinus.control.sensors import Reading, SensorConfig
from echinus.control.yaw_align import YawAlign
from echinus.sim.faults import IMU_FAILSAFE, IMU_OUTAGE, Faults
from echinus.sim.plant import Plant


def kick(state: Any, params: GaitParams) -> None:
    """Start a heading kick in the NumPy law state, as engine.hpp's GaitDrive::kick: the sign alternates,
    the kick lasts params.kick_duration [s] (or is an escape: GaitState.kick_length), the legs that were
    pushing are blamed (dead_stalls > 0); nothing while a kick runs."""
    idle = state.kick_time <= 0.0
    state.sign = np.where(idle, -state.sign, state.sign)
    state.kick_time = np.where(idle, state.kick_length(idle, params, params.kick_duration), state.kick_time)
    state.still_time = np.where(idle, 0.0, state.still_time)
    state.progress = np.where(idle, 0.0, state.progress)
    if params.dead_stalls > 0:
        state.on_stall(idle, params.kick_duration)


def centre_clearance(terrain: Any, position: Any) -> float:
    """Signed distance [m] of the centre to the terrain (z above flat ground when there is none)."""
    return float(centre_clearances(terrain, np.asarray(position, dtype=np.float64)[None])[0])


def centre_clearances(terrain: Any, positions: Any) -> NDArray[np.float64]:
    """``centre_clearance`` of each of (K, 3) centres, in one call to the core."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if terrain is None or len(p) == 0:
        return p[:, 2].copy()
    return np.asarray(terrain.signed_distance(p)[0])


def run_reference(plant: Plant, controller: ClosedLoopController, sensors: SensorConfig, tick: float, steps: int,
                  n_max: int, seed: int, events: Events | None, disturbance: Any,
                  rec: dict[str, Any], faults: Faults | None = None) -> tuple[int, str, float | None, dict[str, Any]]:
    """Fills ``rec`` (n_max rows); returns (ticks run, outcome, stuck time or None, the yaw alignment's
    window counts when it ran)."""
    from echinus.control.engine import build_sensors, fault_schedule

    imu, camera = build_sensors(sensors, seed, faults)
    terrain = getattr(plant, "terrain", None)
    schedule = fault_schedule(events, faults, plant, n_max * tick)
    windows = faults.imu_windows() if faults is not None else []
    last = None
    stuck_time = events.stuck_time if events is not None else None
    stuck_progress = events.stuck_progress if events is not None else 0.05
    watch_t, watch_s = 0.0, 0.0
    tick_dt = steps * plant.dt
    ya = controller.yaw_align
    align = YawAlign(ya, controller.spec.rest_height(), camera.latency, tick) if ya.enabled else None
    ev, k, outcome, stuck_at = 0, 0, "timeout", None
    while k < n_max:
        t = k * tick
        if disturbance is not None and camera.work_due(t):
            r = disturbance(plant, t)
            if isinstance(r, str):
                outcome = r
                break
        while ev < len(schedule) and t >= schedule[ev][0]:
            fire(schedule[ev], plant, controller.tracker)
            ev += 1
        st = plant.state
        frame = camera.read(t, st.position)
        if frame is not None:
            rec["camera"][k] = frame.value
            controller.on_camera(frame)
            if controller.kick_request:
                kick(controller.law.state, controller.gait)
                controller.kick_request = False
            if controller.done:
                outcome = "reached"
                break
            if stuck_time is not None:
                s = controller.tracker.progress
                if s > watch_s + stuck_progress:
                    watch_t, watch_s = t, s
                elif t - watch_t > stuck_time:
                    outcome, stuck_at = "stuck", t
                    break
        reading = imu.read(t, st.orientation)
        if reading is None:  # pragma: no cover - the clock always has a sample at a tick
            raise RuntimeError("IMU produced no sample at a control tick")
        value, stop = reading.value, False
        for start, end, kind in windows:  # engine.hpp's IMU fault windows, in the same order
            if start <= t < end:
                value = last if last is not None else value
                stop = kind == IMU_OUTAGE and t - start >= IMU_FAILSAFE
                break
        last = value
        if align is not None:
            align.imu(value)
            if frame is not None and align.frame(frame.time, frame.value, t, tick):
                controller.align(align.x)
        if stop:
            u = np.zeros(controller.spec.n_legs)
        else:
            u = controller.on_imu(Reading(reading.time, value, reading.received), tick_dt)
        plant.step(u, steps)
        s2 = plant.state
        rec["time"][k], rec["position"][k], rec["orientation"][k] = s2.time, s2.position, s2.orientation
        rec["leg_lengths"][k], rec["commands"][k] = s2.leg_lengths, u
        rec["heading"][k], rec["imu"][k] = controller.heading, value
        rec["yaw"][k] = np.nan if controller.yaw is None else controller.yaw
        k += 1
        if centre_clearance(terrain, s2.position) < 0.0:
            outcome = "fell"
            break
    if outcome == "timeout" and k < n_max:  # pragma: no cover - the loop only leaves early with an outcome
        raise RuntimeError("reference loop ended early")
    return k, outcome, stuck_at, ({"yaw_windows": align.windows, "yaw_used": align.used} if align is not None else {})


__all__ = ["centre_clearance", "centre_clearances", "kick", "run_reference"]
