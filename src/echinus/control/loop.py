"""The two loops of Fig. 7: closed-loop control, open-loop gait generation and open-loop deployment.

Timing (docs/control.md): the controller acts at every IMU sample (the control tick, default 100 Hz:
the prototype's Arduino runs the law at every IMU update); the tracker replans the heading at every
camera frame that arrives (default 30 Hz, with latency and dropouts). The controller sees only the
sensor readings.

One loop, two implementations tested bit-equal against each other:
- ``fast=True``: the compiled loop (cpp/include/echinus/engine.hpp, driven by echinus.control.engine):
  sensors, tracker, watchdogs, events, gait law and plant steps all in C++; one run or a batch on threads
  (``run_closed_loop_batch``); MuJoCo and the SIL firmware plug in through its Plant / Drive interfaces;
- ``fast=False``: the Python reference (echinus.control.reference): ``ClosedLoopController`` called at
  every IMU sample (the place to plug in a controller of your own).

C++ twin: cpp/include/echinus/loop.hpp (the compiled loop in one include: plant, tracker, yaw_align, engine).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.control.controller import ClosedLoopController
from echinus.control.engine import LoopRun, run_many, tick_steps
from echinus.control.events import Events
from echinus.control.gaitfile import GaitFile
from echinus.control.reference import centre_clearances, run_reference
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlignParams
from echinus.sim.faults import Faults
from echinus.sim.plant import Plant
from echinus.util import validation as v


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
    # (K,) [rad] the yaw alignment's estimate the law applied (nan before its first window); None when it did
    # not run (docs/control.md, "Yaw alignment")
    yaw_estimate: NDArray[np.float64] | None = None


@dataclass
class TrialSpec:
    """One closed-loop run for ``run_closed_loop_batch``: the arguments of ``run_closed_loop``."""

    plant: Plant
    controller: ClosedLoopController
    sensors: SensorConfig
    timeout: float
    seed: int = 0
    initial: dict[str, Any] | None = None
    events: Events | None = None
    faults: Faults | None = None
    records: str = "all"  # "score": only time and position are recorded (engine.RECORDS); the others 0 rows


def _start(plant: Plant, controller: ClosedLoopController, initial: dict[str, Any] | None) -> dict[str, Any]:
    """Reset plant and controller; the initial state defaults to resting on whatever terrain is under
    the path's start."""
    init = dict(initial or {})
    terrain = getattr(plant, "terrain", None)
    if "position" not in init:
        x0, y0 = (float(c) for c in controller.path.start)
        z0 = terrain.ground_height(x0, y0) if terrain is not None else 0.0
        init["position"] = (x0, y0, z0 + controller.spec.rest_height())
    plant.reset(**init)
    controller.reset()
    return init


def _make_run(rec: dict[str, Any], k: int, outcome: str, init: dict[str, Any], tick: float,
              controller: ClosedLoopController, extra: dict[str, Any]) -> Run:
    r = {key: a[:k] for key, a in rec.items()}
    return Run(r["time"], r["position"], r["orientation"], r["leg_lengths"], r["commands"], r["heading"], r["imu"],
               r["camera"], outcome=outcome, initial=init, tick_period=tick,
               progress=float(controller.tracker.progress), extra=extra,
               yaw_estimate=r["yaw"] if controller.yaw_align.enabled else None)


def _engine_extra(lr: LoopRun) -> dict[str, Any]:
    if lr.error is not None:
        return {"error": lr.error}
    out: dict[str, Any] = {"stuck_at": float(lr.loop.stuck_at)} if lr.outcome == "stuck" else {}
    if lr.ctl.yaw_align.enabled:
        out.update(yaw_windows=int(lr.loop.yaw_windows), yaw_used=int(lr.loop.yaw_used))
    return out


def run_closed_loop(
    plant: Plant,
    controller: ClosedLoopController,
    sensors: SensorConfig,
    timeout: float,
    seed: int = 0,
    fast: bool = True,
    initial: dict[str, Any] | None = None,
    disturbance: Any = None,
    progress: Any = None,
    events: Events | None = None,
    drive: Any = None,
    faults: Faults | None = None,
) -> Run:
    """Drive ``plant`` along the controller's path until an outcome (docs/control.md): ``reached``,
    ``stuck`` (events.stuck_time), ``fell`` (the centre inside the terrain) or ``timeout`` [s].

    ``fast=True``: the compiled loop (engine.hpp); ``fast=False``: the Python reference (the controller
    called at every IMU tick), bit-equal to it. ``initial`` = kwargs of plant.reset (default: resting at
    the path's start). ``events``: pushes, obstacles appearing, the stuck watchdog (echinus.control.events).
    ``disturbance(plant, t)``, if given, is called at the start of every tick with camera work; a string
    it returns ends the run with that outcome. ``drive``: a law in place of the gait law (the SIL
    firmware, echinus.hw.sil). ``faults``: leg and sensor faults (echinus.sim.faults). ``progress`` is a
    tqdm-like bar (updated at the end).
    """
    init = _start(plant, controller, initial)
    if not fast:
        if drive is not None:
            raise v.ConfigError("fast = False (the Python reference controller) cannot run a drive such as the "
                                "SIL firmware; use fast = True")
        tick, steps = tick_steps(sensors, plant.dt)
        n_max = int(math.ceil(timeout / tick))
        n = controller.spec.n_legs
        rec = {"time": np.empty(n_max), "position": np.empty((n_max, 3)), "orientation": np.empty((n_max, 4)),
               "leg_lengths": np.empty((n_max, n)), "commands": np.empty((n_max, n)), "heading": np.empty(n_max),
               "imu": np.empty((n_max, 4)), "camera": np.full((n_max, 2), np.nan), "yaw": np.empty(n_max)}
        k, outcome, stuck, info = run_reference(plant, controller, sensors, tick, steps, n_max, seed, events,
                                                disturbance, rec, faults)
        run = _make_run(rec, k, outcome, init, tick, controller, {**({"stuck_at": stuck} if stuck is not None else {}),
                                                                  **info})
    else:
        lr = LoopRun(plant, controller, sensors, timeout, seed, events, drive, disturbance, faults)
        lr.run()
        rec = lr.finish()
        run = _make_run(rec, len(rec["time"]), lr.outcome or "timeout", init, lr.tick, controller, _engine_extra(lr))
    if progress is not None and len(run.time):
        progress.update(float(run.time[-1]) - getattr(progress, "n", 0.0))
    return run


def run_closed_loop_batch(trials: list[TrialSpec], threads: int = 0) -> list[Run]:
    """Many closed-loop runs at once on the compiled loop, on ``threads`` threads (0 = all cores); the
    same records as ``run_closed_loop`` for each. A trial whose simulation diverged gets outcome
    "diverged" (its records up to there, the error in ``run.extra["error"]``)."""
    lrs, inits = [], []
    for t in trials:
        inits.append(_start(t.plant, t.controller, t.initial))
        lrs.append(LoopRun(t.plant, t.controller, t.sensors, t.timeout, t.seed, t.events, faults=t.faults,
                           records=t.records))
    run_many(lrs, threads)
    out = []
    for t, lr, init in zip(trials, lrs, inits, strict=True):
        rec = lr.finish()
        out.append(_make_run(rec, len(rec["time"]), lr.outcome or "timeout", init, lr.tick, t.controller,
                             _engine_extra(lr)))
    return out


def generate_gait(
    plant: Plant, controller: ClosedLoopController, timeout: float, seed: int = 0,
    initial: dict[str, Any] | None = None, progress: Any = None,
) -> tuple[GaitFile, Run]:
    """Open-loop gait generation (Fig. 7, left): the closed loop run inside the nominal model with
    ideal sensors; the commands and leg lengths it produced become the gait. The ideal IMU is aligned
    with the camera by construction, so the yaw alignment is not run (a copy of the controller without it)."""
    if controller.yaw_align.enabled:
        controller = dataclasses.replace(controller, yaw_align=YawAlignParams.off())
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


def replay_gait(plant: Plant, gait: GaitFile, initial: dict[str, Any] | None = None) -> Run:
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
    terrain = getattr(plant, "terrain", None)
    fell = bool(np.any(centre_clearances(terrain, np.asarray(out["position"])) < 0.0))
    return Run(time=np.asarray(out["time"]), position=np.asarray(out["position"]),
               orientation=np.asarray(out["orientation"]), leg_lengths=np.asarray(out["leg_lengths"]),
               commands=gait.commands.copy(), heading=np.full(k, np.nan), imu=np.full((k, 4), np.nan),
               camera=np.full((k, 2), np.nan), outcome="fell" if fell else "open-loop",
               initial=init, tick_period=gait.tick_period)
