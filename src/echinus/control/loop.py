"""The two loops of Fig. 7: closed-loop control, open-loop gait generation and open-loop deployment.

Timing (docs/control.md): the controller acts at every IMU sample (the control tick, default 100 Hz:
the prototype's Arduino runs the law at every IMU update); the tracker replans the heading at every
camera frame that arrives (default 30 Hz, with latency and dropouts). The controller sees only the
sensor readings.

Two equivalent implementations of the loop, tested against each other:
- ``fast=True``: between camera frames the gait law runs in C++ (``World.run_gait``), with the IMU's
  errors drawn in Python beforehand from the same random stream;
- ``fast=False``: a Python ``ClosedLoopController`` is called at every IMU sample (any plant, e.g.
  MuJoCo, and the place to plug in a controller of your own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus import _core
from echinus.control.controller import ClosedLoopController, core_gait_params
from echinus.control.gait import GaitParams
from echinus.control.gaitfile import GaitFile
from echinus.control.sensors import Camera, Imu, SensorConfig
from echinus.util import validation as v
from echinus.util.quat import quat_mul


@dataclass
class Run:
    """The record of one run, one row per control tick (values at the end of the tick)."""

    time: NDArray[np.float64]
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    leg_lengths: NDArray[np.float64]
    commands: NDArray[np.float64]
    heading: NDArray[np.float64]  # [rad] commanded during the tick (nan in open loop)
    imu: NDArray[np.float64]  # (K, 4) attitude the controller saw (nan in open loop)
    camera: NDArray[np.float64]  # (K, 2) camera x, y that arrived at the tick's start (nan if none)
    outcome: str
    initial: dict[str, Any]
    tick_period: float
    progress: float = 0.0  # [m] tracker progress (closed loop)
    extra: dict[str, Any] = field(default_factory=dict)


def _ticks_until_camera(camera: Camera, tick: float, k0: int) -> int:
    """Ticks from tick k0 until (excluding) the next tick at whose start the camera has something to
    do: a capture is due or a captured frame is delivered (after its latency)."""
    nxt = camera._clock.k / camera.rate  # next capture time
    if camera._queue:
        nxt = min(nxt, camera._queue[0].received)
    k = max(k0, int(math.ceil(nxt / tick - 1e-9)))
    return max(1, k - k0)


def _imu_errors(imu: Imu, times: NDArray[np.float64]) -> NDArray[np.float64]:
    """The IMU's (left, right) error quaternions per sample, as ``Imu.read`` would apply them."""
    return imu.errors(times)


def run_closed_loop(
    plant: Any,
    controller: ClosedLoopController,
    sensors: SensorConfig,
    timeout: float,
    seed: int = 0,
    fast: bool = True,
    initial: dict[str, Any] | None = None,
    disturbance: Any = None,
    progress: Any = None,
) -> Run:
    """Drive ``plant`` along the controller's path until it is reached or ``timeout`` [s] passes.

    ``initial`` = kwargs of plant.reset (default: resting at the path's start). ``disturbance(plant, t)``
    is called at every camera event (pushes, forces, obstacles appearing); if it returns a string the
    run ends with that outcome (e.g. ``"stuck"``). ``progress`` is a tqdm-like bar.
    """
    spec = controller.spec
    imu, camera = sensors.build(seed)
    tick = 1.0 / sensors.imu_rate
    steps = int(round(tick / plant.dt))
    if steps < 1 or abs(steps * plant.dt - tick) > 1e-9:
        raise v.ConfigError(f"imu_rate = {sensors.imu_rate:g} Hz: its period must be a whole number of steps of "
                            f"dt = {plant.dt:g} s")
    init = dict(initial or {})
    terrain = getattr(plant, "terrain", None)
    if "position" not in init:  # resting on whatever terrain is under the path's start
        x0, y0 = (float(c) for c in controller.path.start)
        z0 = terrain.ground_height(x0, y0) if terrain is not None else 0.0
        init["position"] = (x0, y0, z0 + spec.rest_height())
    plant.reset(**init)
    controller.reset()
    init_q = plant.state.orientation.copy()
    n_max = int(math.ceil(timeout / tick))
    n = spec.n_legs
    rec = {"time": np.empty(n_max), "position": np.empty((n_max, 3)), "orientation": np.empty((n_max, 4)),
           "leg_lengths": np.empty((n_max, n)), "commands": np.empty((n_max, n)), "heading": np.empty(n_max),
           "imu": np.empty((n_max, 4)), "camera": np.full((n_max, 2), np.nan)}
    imu_err = np.empty((n_max, 8)) if fast else None  # the readings are formed once at the end
    params = core_gait_params(controller.gait, spec)
    gstate = _core.GaitState()
    outcome = "timeout"
    k = 0
    # Fallen = the centre went into the terrain (through a board, under the floor). The centre may
    # come close to a board it straddles, so nearness alone is not a fall.
    clear_fell = 0.0
    next_event = 0  # the next tick with camera work: the fast path steps from one to the next
    while k < n_max:
        t = k * tick
        st = plant.state
        frame = camera.read(t, st.position)
        if frame is not None:
            rec["camera"][k] = frame.value
            controller.on_camera(frame)
            if controller.kick_request:
                _kick(gstate if fast else controller.law.state, controller.gait)
                controller.kick_request = False
        if k >= next_event:
            next_event = k + _ticks_until_camera(camera, tick, k)
            if disturbance is not None:  # at camera events only, in both implementations
                stop = disturbance(plant, t)
                if isinstance(stop, str):
                    outcome = stop
                    break
                st = plant.state
        if controller.done:
            outcome = "reached"
            break
        k0 = k
        if fast:
            m = min(next_event - k, n_max - k)
            times = (k + np.arange(m, dtype=np.float64)) * tick
            err = _imu_errors(imu, times)
            out = plant.run_gait(gstate, params, controller.heading, steps, m, err)
            sl = slice(k, k + m)
            for key in ("time", "position", "orientation", "leg_lengths", "commands"):
                rec[key][sl] = out[key]
            rec["heading"][sl] = controller.heading
            assert imu_err is not None
            imu_err[sl] = err
            k += m
        else:
            reading = imu.read(t, st.orientation)
            if reading is None:  # pragma: no cover - the clock always has a sample at a tick
                raise RuntimeError("IMU produced no sample at a control tick")
            u = controller.on_imu(reading, steps * plant.dt)  # the same tick length the compiled loop uses
            plant.step(u, steps)
            s2 = plant.state
            rec["time"][k], rec["position"][k], rec["orientation"][k] = s2.time, s2.position, s2.orientation
            rec["leg_lengths"][k], rec["commands"][k] = s2.leg_lengths, u
            rec["heading"][k], rec["imu"][k] = controller.heading, reading.value
            k += 1
        if progress is not None:
            progress.update(float(rec["time"][k - 1]) - progress.n if hasattr(progress, "n") else 0)
        fell = _first_fall(terrain, rec["position"][k0:k], clear_fell)
        if fell is not None:
            k = k0 + fell + 1
            outcome = "fell"
            break
    if imu_err is not None and k:
        # The attitude each tick's law saw: the error quaternions around the attitude at the tick's start.
        q_start = np.vstack([init_q[None], rec["orientation"][: k - 1]])
        rec["imu"][:k] = _apply_errors(imu_err[:k], q_start)
    r = {key: a[:k] for key, a in rec.items()}
    return Run(r["time"], r["position"], r["orientation"], r["leg_lengths"], r["commands"], r["heading"], r["imu"],
               r["camera"], outcome=outcome, initial=init, tick_period=tick,
               progress=float(controller.tracker.progress))


def _first_fall(terrain: Any, positions: NDArray[np.float64], clearance: float) -> int | None:
    """Index of the first centre closer than ``clearance`` to the terrain, i.e. inside it for 0 (flat
    ground at z = 0 when the plant has none), or None."""
    if len(positions) == 0:
        return None
    d = terrain.signed_distance(positions)[0] if terrain is not None else positions[:, 2]
    low = np.flatnonzero(d < clearance)
    return int(low[0]) if low.size else None


def _kick(state: Any, gait: GaitParams) -> None:
    """Start a heading kick in the law's state (C++ GaitState or the NumPy GaitState), as the law's
    watchdog would: the sign alternates, the kick lasts gait.kick_duration."""
    if isinstance(state, _core.GaitState):
        if state.kick_time <= 0.0:
            state.sign = -state.sign
            state.kick_time = gait.kick_duration
            state.still_time = 0.0
            state.progress = 0.0
        return
    idle = state.kick_time <= 0.0
    state.sign = np.where(idle, -state.sign, state.sign)
    state.kick_time = np.where(idle, gait.kick_duration, state.kick_time)
    state.still_time = np.where(idle, 0.0, state.still_time)
    state.progress = np.where(idle, 0.0, state.progress)


def _apply_errors(err: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The readings the IMU gave: left * q * right, normalised (for the record)."""
    m = quat_mul(quat_mul(err[:, :4], q), err[:, 4:])
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def generate_gait(
    plant: Any, controller: ClosedLoopController, timeout: float, seed: int = 0,
    initial: dict[str, Any] | None = None, progress: Any = None,
) -> tuple[GaitFile, Run]:
    """Open-loop gait generation (Fig. 7, left): the closed loop run inside the nominal model with
    ideal sensors; the commands and leg lengths it produced become the gait."""
    run = run_closed_loop(plant, controller, SensorConfig.ideal(), timeout, seed, fast=True, initial=initial,
                          progress=progress)
    meta = {"gait": controller.gait.to_dict(), "path": {"name": controller.path.name,
                                                         "points": controller.path.points.tolist(),
                                                         "closed": controller.path.closed},
            "seed": seed, "plant": getattr(plant, "kind", "nominal"), "dt_s": plant.dt,
            "generation_outcome": run.outcome}
    init = {k: np.asarray(val, dtype=np.float64).tolist() for k, val in run.initial.items()}
    g = GaitFile(controller.spec, run.tick_period, run.commands.copy(), run.leg_lengths.copy(), init, meta)
    return g, run


def replay_gait(plant: Any, gait: GaitFile, initial: dict[str, Any] | None = None) -> Run:
    """Open-loop deployment: the gait's commands applied tick by tick, no feedback at all."""
    steps = int(round(gait.tick_period / plant.dt))
    if steps < 1 or abs(steps * plant.dt - gait.tick_period) > 1e-9:
        raise v.ConfigError(f"gait tick_period = {gait.tick_period:g} s is not a whole number of plant steps "
                            f"(dt = {plant.dt:g} s)")
    init = dict(gait.initial if initial is None else initial)
    plant.reset(**init)
    if hasattr(plant, "rollout"):
        out = plant.rollout(gait.commands, steps)
    else:  # a plant without a compiled rollout
        rows = []
        for u in gait.commands:
            plant.step(u, steps)
            rows.append(plant.state)
        out = {"time": np.array([s.time for s in rows]), "position": np.array([s.position for s in rows]),
               "orientation": np.array([s.orientation for s in rows]),
               "leg_lengths": np.array([s.leg_lengths for s in rows])}
    k = gait.ticks
    fell = _first_fall(getattr(plant, "terrain", None), np.asarray(out["position"]), 0.0)
    return Run(time=np.asarray(out["time"]), position=np.asarray(out["position"]),
               orientation=np.asarray(out["orientation"]), leg_lengths=np.asarray(out["leg_lengths"]),
               commands=gait.commands.copy(), heading=np.full(k, np.nan), imu=np.full((k, 4), np.nan),
               camera=np.full((k, 2), np.nan), outcome="fell" if fell is not None else "open-loop",
               initial=init, tick_period=gait.tick_period)
