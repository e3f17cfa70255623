"""The two loops of Fig. 7: closed-loop tracking, open-loop gait generation and deployment."""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import pytest

import echinus as ec
from echinus.control.controller import ClosedLoopController
from echinus.control.events import Events, ObstacleAppears, Push
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import TrialSpec, generate_gait, replay_gait, run_closed_loop, run_closed_loop_batch
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.tracker import CircleObstacle
from echinus.eval.scoring import score_run
from echinus.sim.plants import draw_prototype, make_plant
from echinus.util.validation import ConfigError

SPEC = ec.RobotSpec.paper12()
TIMEOUT = 400.0


@pytest.mark.parametrize("name", ["line", "s", "o"])
def test_closed_loop_on_nominal_plant_tracks_to_completion(name: str) -> None:
    path = Route.preset(name)
    run = run_closed_loop(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path), SensorConfig(), TIMEOUT, 0)
    score = score_run(run, path, SPEC)
    assert run.outcome == "reached"
    assert score.completion > 0.95
    assert score.mean_cross_track < 0.05  # the bound: 5 cm


@cache
def _nominal_gait(name: str) -> GaitFile:
    path = Route.preset(name)
    gait, gen = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path), TIMEOUT, 0)
    assert gen.outcome == "reached"
    return gait


@pytest.mark.parametrize("name", ["s", "o"])
def test_closed_loop_beats_open_loop_replay_on_the_prototype(name: str) -> None:
    path = Route.preset(name)
    gait = _nominal_gait(name)
    closed, opened = [], []
    for seed in range(5):
        plant = make_plant("prototype", SPEC, seed=seed)
        run = run_closed_loop(plant, ClosedLoopController(SPEC, path), SensorConfig().scaled(plant.noise_scale),
                              TIMEOUT, seed)
        closed.append(score_run(run, path, SPEC).mean_cross_track)
        opened.append(score_run(replay_gait(make_plant("prototype", SPEC, seed=seed), gait), path, SPEC)
                      .mean_cross_track)
    assert np.mean(closed) < np.mean(opened)


def test_gait_file_replayed_on_the_same_nominal_plant_reproduces_the_run(tmp_path: FsPath) -> None:
    path = Route.line(1.0)
    gait, gen = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path), 120.0, 0)
    gait.write(tmp_path / "g.csv")
    back = GaitFile.read(tmp_path / "g.csv", robot=SPEC)
    np.testing.assert_array_equal(back.commands, gait.commands)
    run = replay_gait(make_plant("nominal", SPEC), back)
    np.testing.assert_array_equal(run.position, gen.position)
    np.testing.assert_array_equal(run.orientation, gen.orientation)
    np.testing.assert_array_equal(run.leg_lengths, back.leg_lengths)
    # The same run replayed is the same success: an open-loop replay that did not fall is scored on
    # where it ended, never labelled a fall.
    assert gen.outcome == "reached" and run.outcome == "open-loop"
    assert score_run(run, path, SPEC).outcome == "reached"


def _both(plant_kind: str, path: Route, sensors: SensorConfig, timeout: float, seed: int, **kw: Any) -> list[Any]:
    runs = []
    for fast in (True, False):
        plant = make_plant(plant_kind, SPEC, seed=seed)
        runs.append(run_closed_loop(plant, ClosedLoopController(SPEC, path), sensors, timeout, seed, fast=fast, **kw))
    a, b = runs
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome and a.progress == b.progress and a.extra == b.extra
    return runs


@pytest.mark.fp_sensitive  # the Python reference's NumPy must give the core's bits whatever its kernels
def test_compiled_loop_equals_the_python_controller_exactly() -> None:
    a, _ = _both("prototype", Route.preset("s"), SensorConfig().scaled(2.0), 20.0, 3)
    assert np.linalg.norm(a.position[-1, :2]) > 0.1  # it moved


def test_compiled_loop_equals_the_reference_with_pushes() -> None:
    ev = Events(pushes=(Push(3.0, 0.5, 1.0), Push(6.0, 3.0, -1.0, "force", 1.0)))
    a, _ = _both("nominal", Route.line(1.5), SensorConfig(), 10.0, 1, events=ev)
    quiet = run_closed_loop(make_plant("nominal", SPEC, seed=1), ClosedLoopController(SPEC, Route.line(1.5)),
                            SensorConfig(), 10.0, 1)
    k = int(round(3.0 / a.tick_period))  # the impulse fires at the start of tick 300
    np.testing.assert_array_equal(a.position[:k], quiet.position[:k])
    assert not np.array_equal(a.position[k], quiet.position[k])


def test_compiled_loop_equals_the_reference_with_an_obstacle_appearing() -> None:
    obstacle = CircleObstacle((1.0, 0.05), 0.1)
    ev = Events(obstacles=(ObstacleAppears(2.0, obstacle),))
    a, _ = _both("nominal", Route.line(2.0), SensorConfig(), 25.0, 1, events=ev)
    # it went round: no centre within the obstacle's radius + the robot's reach of its centre after 2 s
    d = np.hypot(a.position[:, 0] - 1.0, a.position[:, 1] - 0.05)
    assert d[a.time > 2.0].min() > 0.1 + SPEC.leg_length_min


def test_compiled_loop_equals_the_reference_with_camera_dropout_and_latency() -> None:
    cfg = SensorConfig(camera_rate=25.0, camera_dropout=0.3, camera_latency=0.12)
    a, _ = _both("nominal", Route.preset("s"), cfg, 15.0, 2)
    frames = np.flatnonzero(~np.isnan(a.camera[:, 0]))
    assert 0.5 < len(frames) / (15.0 * 25.0) < 0.9  # ~30 % lost


def test_stuck_watchdog_ends_the_run_in_both_loops() -> None:
    ev = Events(stuck_time=1.0, stuck_progress=0.3)  # 0.3 m in 1 s is more than the robot rolls
    a, _ = _both("nominal", Route.line(1.0), SensorConfig(), 20.0, 1, events=ev)
    assert a.outcome == "stuck" and 1.0 < a.extra["stuck_at"] < 1.5


def test_fell_is_the_centre_inside_the_terrain_in_both_loops() -> None:
    # 30 kN straight down from t = 0.5 s drives the centre through the soft floor within a few ticks
    ev = Events(pushes=(Push(0.5, 3e4, 0.0, "force", 1.0, elevation=-math.pi / 2),))
    a, _ = _both("nominal", Route.line(1.0), SensorConfig(), 3.0, 1, events=ev)
    assert a.outcome == "fell" and a.position[-1, 2] < 0.0 and np.all(a.position[:-1, 2] >= 0.0)
    assert 0.5 < a.time[-1] < 0.6


def test_disturbance_callback_is_called_at_the_same_ticks_in_both_loops() -> None:
    seen: list[list[float]] = [[], []]

    def make(i: int) -> Any:
        def cb(_plant: Any, t: float) -> str | None:
            seen[i].append(t)
            return "stopped" if t >= 2.0 else None
        return cb
    runs = []
    for i, fast in enumerate((True, False)):
        runs.append(run_closed_loop(make_plant("nominal", SPEC), ClosedLoopController(SPEC, Route.line(1.0)),
                                    SensorConfig(), 5.0, 0, fast=fast, disturbance=make(i)))
    assert seen[0] == seen[1] and runs[0].outcome == runs[1].outcome == "stopped"
    np.testing.assert_array_equal(runs[0].position, runs[1].position)


def test_batch_equals_single_runs() -> None:
    path = Route.preset("s")
    specs = [TrialSpec(make_plant("prototype", SPEC, seed=s), ClosedLoopController(SPEC, path),
                       SensorConfig().scaled(2.0), 8.0, s) for s in range(3)]
    batch = run_closed_loop_batch(specs, threads=2)
    for s, b in enumerate(batch):
        one = run_closed_loop(make_plant("prototype", SPEC, seed=s), ClosedLoopController(SPEC, path),
                              SensorConfig().scaled(2.0), 8.0, s)
        np.testing.assert_array_equal(b.position, one.position)
        np.testing.assert_array_equal(b.commands, one.commands)


def test_controller_sees_only_sensors_at_their_rates() -> None:
    path = Route.line(1.0)
    cfg = SensorConfig(camera_rate=20.0, camera_dropout=0.2)
    run = run_closed_loop(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path), cfg, 10.0, 0)
    frames = np.flatnonzero(~np.isnan(run.camera[:, 0]))
    # 20 Hz camera, 100 Hz ticks: frames at most every 5 ticks; ~20 % of them lost.
    assert np.all(np.diff(frames) >= 5)
    assert 0.65 < len(frames) / (10.0 * 20.0) < 0.95
    # The attitude the controller saw differs from the truth by the IMU noise (0.5 deg per axis).
    err = 2 * np.degrees(np.arccos(np.clip(np.abs(np.sum(run.imu[1:] * run.orientation[:-1], axis=1)), 0, 1)))
    assert 0.2 < np.median(err) < 2.0


def test_prototype_draws_are_reproducible_and_spread() -> None:
    a, b = draw_prototype(SPEC, ec.ContactParams(), 4), draw_prototype(SPEC, ec.ContactParams(), 4)
    assert a.to_dict() == b.to_dict()
    draws = [draw_prototype(SPEC, ec.ContactParams(), s) for s in range(40)]
    mu = np.array([d.mu_s for d in draws])
    assert 0.54 <= mu.min() and mu.max() <= 0.66 and mu.std() > 0.02
    gains = np.concatenate([d.leg_gains for d in draws])
    assert 0.94 <= gains.min() and gains.max() <= 1.06


def test_unknown_plant_and_bad_gait_params() -> None:
    with pytest.raises(ValueError, match="plant = 'real' is unknown; allowed: nominal, prototype, mujoco"):
        make_plant("real", SPEC)
    with pytest.raises(ValueError, match="path = 'zigzag' is unknown"):
        Route.preset("zigzag")
    with pytest.raises(ValueError, match="alpha_deg = 80.*beta"):
        ec.GaitParams(alpha_deg=80.0, beta_deg=70.0)
    with pytest.raises(ValueError, match="beta_deg = 95"):
        ec.GaitParams(alpha_deg=20.0, beta_deg=95.0)


def _small_gait(tmp_path: FsPath) -> FsPath:
    gait, _ = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, Route.line(0.5)), 5.0, 0)
    return gait.write(tmp_path / "g.csv")[0]


def test_truncated_edited_or_foreign_gait_files_are_refused(tmp_path: FsPath) -> None:
    p = _small_gait(tmp_path)
    text = p.read_text()
    p.write_text(text[: len(text) // 2])
    with pytest.raises(ValueError, match="truncated or edited"):
        GaitFile.read(p)
    p.write_text(text)
    GaitFile.read(p)
    with pytest.raises(ValueError, match="made for robot 'paper12' \\(12 legs\\).*'fibonacci14' \\(14 legs\\)"):
        GaitFile.read(p, robot=ec.RobotSpec.fibonacci(14))
    p.with_suffix(".json").unlink()
    with pytest.raises(ValueError, match="sidecar g.json is missing"):
        GaitFile.read(p)
    with pytest.raises(ValueError, match="no such file"):
        GaitFile.read(tmp_path / "nope.csv")


def test_compiled_loop_equals_the_python_controller_with_a_push() -> None:
    path = Route.line(1.0)

    def push(plant: object, t: float) -> None:
        if 5.0 <= t < 5.02:
            plant.apply_impulse((0.0, 1.2, 0.0))  # type: ignore[attr-defined]

    runs = [run_closed_loop(make_plant("prototype", SPEC, seed=3), ClosedLoopController(SPEC, path),
                            SensorConfig(), 12.0, 3, fast=fast, disturbance=push) for fast in (True, False)]
    np.testing.assert_array_equal(runs[0].commands, runs[1].commands)
    np.testing.assert_array_equal(runs[0].position, runs[1].position)


def test_start_and_fall_are_measured_from_the_terrain() -> None:
    # Downhill on a 10 deg slope and on a raised floor: the robot starts on the surface and is not
    # declared fallen for being low in world z.
    for terrain in (ec.Terrain.slope(10.0), ec.Terrain.flat(0.3)):
        run = run_closed_loop(make_plant("nominal", SPEC, terrain=terrain), ClosedLoopController(SPEC, Route.line(1.0)),
                              SensorConfig(), 10.0, 0)
        assert run.outcome != "fell"
        assert run.initial["position"][2] == pytest.approx(terrain.ground_height(0, 0) + SPEC.rest_height(), abs=1e-5)
        assert run.position[-1, 0] > 0.1  # it rolled


def test_mujoco_behind_the_plant_interface_equals_the_reference() -> None:
    pytest.importorskip("mujoco")
    a, _ = _both("mujoco", Route.line(1.0), SensorConfig(), 3.0, 0)
    assert a.position[-1, 0] - a.position[0, 0] > 0.05  # it rolled forward


def test_score_records_are_the_full_records_columns() -> None:
    # records="score" (engine.RECORDS) writes time and position only, the same values as a run that
    # records everything; the columns not kept have 0 rows, so reading one by mistake fails loudly.
    path = Route.preset("s")
    runs = [run_closed_loop_batch([TrialSpec(make_plant("prototype", SPEC, seed=3), ClosedLoopController(SPEC, path),
                                             SensorConfig(), 8.0, 3, records=r)], threads=1)[0]
            for r in ("all", "score")]
    full, lean = runs
    assert len(full.time) == 800 and full.outcome == lean.outcome
    np.testing.assert_array_equal(lean.time, full.time)
    np.testing.assert_array_equal(lean.position, full.position)
    assert lean.commands.shape == (0, SPEC.n_legs) and lean.imu.shape == (0, 4) and lean.camera.shape == (0, 2)
    with pytest.raises(ConfigError, match="records = 'some' is unknown"):
        run_closed_loop_batch([TrialSpec(make_plant("nominal", SPEC), ClosedLoopController(SPEC, path),
                                         SensorConfig(), 1.0, 0, records="some")])
