"""The two loops of Fig. 7: closed-loop tracking, open-loop gait generation and deployment."""

from __future__ import annotations

from functools import cache
from pathlib import Path as FsPath

import numpy as np
import pytest

import echinus as ec
from echinus.control.controller import ClosedLoopController
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import generate_gait, replay_gait, run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.scoring import score_run
from echinus.sim.plants import draw_prototype, make_plant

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


def test_compiled_loop_equals_the_python_controller_exactly() -> None:
    path = Route.preset("s")
    runs = []
    for fast in (True, False):
        plant = make_plant("prototype", SPEC, seed=3)
        runs.append(run_closed_loop(plant, ClosedLoopController(SPEC, path), SensorConfig().scaled(2.0), 20.0, 3,
                                    fast=fast))
    a, b = runs
    np.testing.assert_array_equal(a.commands, b.commands)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_allclose(a.imu, b.imu, atol=1e-15)
    assert np.linalg.norm(a.position[-1, :2]) > 0.1  # it moved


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
