"""Designed calibration runs (echinus.calibration.design, `echinus calibrate --plan`)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from echinus.calibration import design
from echinus.calibration.logs import load_run
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import replay_gait
from echinus.control.sensors import SensorConfig
from echinus.model.contact import ContactParams
from echinus.model.robot import RobotSpec
from echinus.sim.plants import make_plant

SPEC = RobotSpec.paper12()


@pytest.fixture(scope="module")
def plan() -> design.Plan:
    return design.design(threads=1)  # the default 120 s plan


def _s_run_information(duration: float) -> np.ndarray:
    """J^T J of a closed-loop S run of ``duration`` on the nominal model (perfect sensors), windowed as
    `echinus calibrate` windows an S run (2 s windows)."""
    from echinus.control.controller import ClosedLoopController
    from echinus.control.gait import GaitParams
    from echinus.control.loop import generate_gait
    from echinus.control.routes import Route

    _, run = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, Route.preset("s"), GaitParams()),
                           duration, 0)
    ori = np.vstack([run.initial.get("orientation", (1.0, 0.0, 0.0, 0.0)), run.orientation[:-1]])  # tick starts
    pos = np.vstack([run.initial["position"], run.position[:-1]])
    log = design.synthetic_log(SPEC, make_plant("nominal", SPEC).terrain, 5e-4, run.tick_period, run.commands, ori,
                               pos, np.full(SPEC.n_legs, SPEC.leg_length_min), 30.0)
    return design.run_information(log, ContactParams(), 2.0, threads=1, roll_tilt=math.radians(2.0))[0]


def test_plan_sees_every_gain(plan: design.Plan) -> None:
    gains = list(range(2, 2 + SPEC.n_legs))
    assert design.block_min_eig(plan.info, gains) > 0.0  # every leg was under the robot in some probe
    sd = design.crb(plan.info)[gains]
    assert np.all(np.isfinite(sd)) and np.max(sd) < 0.01  # the Cramer-Rao bound (sensor noise, start error)


@pytest.mark.xfail(strict=True, reason="measured (docs/calibration.md, 'Designed runs'): an S run of the same "
                   "125 s has the larger smallest eigenvalue over the gains (11760 vs 8481 with the start offset as "
                   "nuisance): its windows near tipping edges carry more information per second than the probes")
def test_plan_has_more_gain_information_than_an_s_run_of_the_same_length(plan: design.Plan) -> None:
    gains = list(range(2, 2 + SPEC.n_legs))
    assert design.block_min_eig(plan.info, gains) > design.block_min_eig(_s_run_information(plan.duration), gains)


def test_plan_is_a_deployable_gait_and_ends_retracted(plan: design.Plan, tmp_path) -> None:
    made = design.write_plan(plan, tmp_path / "plan")
    assert [p.name for p in made] == list(design.PLAN_OUTPUTS)
    g = GaitFile.read(tmp_path / "plan" / "gait.csv", robot=SPEC)
    assert g.ticks == len(plan.commands) and g.tick_period == pytest.approx(0.01)
    assert np.all(np.abs(g.commands) <= SPEC.leg_speed)
    # every leg back at its stop at the end (so the lengths integrated from the commands are exact)
    assert np.allclose(g.leg_lengths[-1], SPEC.leg_length_min, atol=1e-9)
    js = json.loads((tmp_path / "plan" / "plan.json").read_text())
    assert js["calibrate"]["windows"] == plan.windows and js["duration_s"] == pytest.approx(g.duration)
    kinds = [s["kind"] for s in js["segments"]]
    assert "probe" in kinds and "roll" in kinds


def test_record_is_the_open_loop_replay_with_sensors(tmp_path) -> None:
    p = design.design(budget_s=10.0, threads=1)
    g = p.gait()
    ref = replay_gait(make_plant("prototype", SPEC, seed=1, prototype=10000), g)
    plant = make_plant("prototype", SPEC, seed=1, prototype=10000)
    run = design.record(plant, g, SensorConfig().scaled(2.0), 1)
    np.testing.assert_array_equal(run.position, ref.position)  # reading the sensors does not touch the physics
    assert np.all(np.isfinite(run.imu)) and np.count_nonzero(np.isfinite(run.camera[:, 0])) > 200
    # the IMU reads the true attitude at the tick's start within its noise (2 x 0.5 deg on the prototype)
    err = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(run.imu[1:] * ref.orientation[:-1], axis=1)), 0, 1)))
    assert np.median(err) < 3.0


def test_fit_on_a_short_plan_recovers_a_perturbed_gain(tmp_path) -> None:
    """A dev robot: the nominal one with the gain of the first probed leg 3 % fast, recorded with the
    prototype's sensor noise; the fit (other parameters held at the truth) finds it within its interval."""
    from echinus.calibration.report import calibrate
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig, write_run
    from echinus.eval.scoring import score_run

    p = design.design(budget_s=12.0, threads=1)
    probe = next(s for s in p.segments if s.kind == "probe")
    leg = probe.legs[0]
    gains = np.ones(SPEC.n_legs)
    gains[leg] = 1.03
    fast = make_plant("nominal", RobotSpec(**{**SPEC.__dict__, "leg_speed": SPEC.leg_speed * 1.03}))
    fast.set_leg_gains(gains)
    run = design.record(fast, p.gait(), SensorConfig().scaled(2.0), 7)
    cfg = RunConfig(controller="open", plant="nominal", seed=7, path=Route.preset("line"), timeout=p.duration + 1)
    write_run(tmp_path / "run", cfg, run, score_run(run, cfg.path, SPEC), {}, html=False, plot=False)
    assert load_run(tmp_path / "run").ticks == len(p.commands)
    others = ",".join(f"leg_gain_{i}=1" for i in range(SPEC.n_legs) if i != leg)
    hold = {"mu_s": 0.6, "k_n": ContactParams().k_n, "imu_yaw_offset": 0.0,
            "imu_yaw_rate": SensorConfig().scaled(2.0).imu_yaw_drift}
    from echinus.calibration.fit import parse_hold

    hold.update(parse_hold(others))
    res, _ = calibrate([tmp_path / "run"], tmp_path / "fit", window_s=p.window_s, per_run=p.windows + 10,
                       max_iter=4, threads=1, progress=False, hold=hold, roll_tilt_deg=math.degrees(design.ROLL_TILT),
                       still_xy=True)
    lo, hi = res.ci[f"leg_gain_{leg}"]
    g = res.params.gains[leg]
    assert lo <= 1.03 <= hi
    assert abs(g - 1.03) < 0.01 and lo > 1.0  # found, and the interval tells it from the nominal 1


@pytest.fixture(scope="module")
def settled() -> design.Plan:
    return design.design(budget_s=30.0, threads=1, settle_s=1.0, through_rolls=True)


def _nominal_log(plan: design.Plan):
    """The plan run on the nominal model, recorded with perfect sensors: (log, attitude at each tick's start)."""
    run = replay_gait(make_plant("nominal", SPEC), plan.gait())
    ori = np.vstack([plan.initial["orientation"], run.orientation[:-1]])
    pos = np.vstack([plan.initial["position"], run.position[:-1]])
    log = design.synthetic_log(SPEC, make_plant("nominal", SPEC).terrain, plan.dt, plan.tick, plan.commands, ori, pos,
                               np.array(plan.initial["leg_lengths"]), 30.0)
    return log, ori


def _start_rates(plan: design.Plan) -> list[float]:
    """[deg/s] the nominal robot's turning rate over the 0.1 s before each window calibrate takes from the
    plan, windows ending before each roll (choose_windows with --roll-tilt 3 and the plan's --still on the
    noise-free nominal run). Through the rolls the tiling can start a window where a leg has just begun to
    push (commanded, quasi-static: 8.7 deg/s on the settled 30 s plan), which the still test cannot see."""
    from echinus.calibration.logs import choose_windows
    from echinus.calibration.problem import rotvec_between

    log, ori = _nominal_log(plan)
    wins = choose_windows([log], plan.window_s, 10_000, roll_tilt=design.ROLL_TILT, still_s=plan.still_s)
    return [math.degrees(float(np.linalg.norm(rotvec_between(ori[w.start - 10][None], ori[w.start][None])))) / 0.1
            for w in wins]


def test_settled_plan_starts_every_window_at_rest(plan: design.Plan, settled: design.Plan) -> None:
    """The plan of before starts windows while the robot still turns after a roll (tens of deg/s: the
    settling bias of docs/calibration.md); with ``settle_s`` every window starts from rest, as simulated."""
    assert max(_start_rates(plan)) > 5.0
    assert settled.still_s == 1.0 and any(s.kind == "roll" for s in settled.segments)
    rates = _start_rates(settled)
    assert max(rates) < 0.2
    js = design.plan_json(settled)
    assert js["calibrate"]["still_s"] == 1.0
    assert js["calibrate"]["command"].endswith("--roll-tilt 30 --still-xy --still 1")
    assert "still_s" not in design.plan_json(plan)["calibrate"]  # the plan of before: the same plan.json


def test_windows_through_the_rolls_bound_mu_s_and_the_gains(settled: design.Plan) -> None:
    """The same commands windowed as before (each window ending 0.5 s before a roll) and through the rolls
    (the plan's --roll-tilt 30): the tip and the landing carry the information about mu_s, which the
    quasi-static probes lack (docs/calibration.md "Windows through the rolls")."""
    log, _ = _nominal_log(settled)
    cut = design.run_information(log, ContactParams(), settled.window_s, threads=1, still_s=settled.still_s)[0]
    sd_cut, sd = design.crb(cut), design.crb(settled.info)
    # measured: 58 % cut at the rolls, 1.5 % through them (the 30 s plan: 2 rolls)
    assert sd[0] < 0.1 * sd_cut[0] and sd[0] < 0.03


def test_cli_plan_writes_the_files_and_refuses_bad_input(tmp_path, capsys) -> None:
    from echinus.cli import main

    assert main(["calibrate", "--plan", "--budget", "10", "--out", str(tmp_path / "p"), "--quiet"]) == 0
    for name in design.PLAN_OUTPUTS:
        assert (tmp_path / "p" / name).is_file()
    assert "echinus calibrate RUN --window 6" in capsys.readouterr().out
    bad = [(["--plan", "--budget", "5"], "--budget"),
           (["--plan", str(tmp_path / "p")], "takes no run folders"),
           (["--plan", "--window", "1"], "--window"),
           ([], "at least one run folder"),
           ([str(tmp_path / "p"), "--budget", "20"], "--plan only"),
           (["--plan", "--hold", "mu_s=0.6"], "--hold is for fitting"),
           (["--plan", "--settle", "9"], "--settle"),
           ([str(tmp_path / "p"), "--settle", "1"], "--plan only"),
           ([str(tmp_path / "p"), "--still", "-1"], "--still"),
           ([str(tmp_path / "p"), "--through-rolls"], "--plan only"),
           (["--plan", "--settle", "-0.5"], "--settle = -0.5 is outside the allowed range [0, 5] s"),
           (["--plan", "--settle", "nan"], "--settle = nan must be finite"),
           ([str(tmp_path / "p"), "--still", "6"], "--still = 6.0 is outside the allowed range [0, 5] s"),
           ([str(tmp_path / "p"), "--roll-tilt", "0.1"], "--roll-tilt = 0.1 is outside the allowed range [0.5, 30]"),
           ([str(tmp_path / "p"), "--roll-tilt", "31"], "--roll-tilt = 31.0 is outside the allowed range [0.5, 30]"),
           # the fit's flags with --plan were dropped without a word: refused, naming the flag
           (["--plan", "--roll-tilt", "30"], "--roll-tilt is for fitting"),
           (["--plan", "--roll-tilt", "0"], "--roll-tilt is for fitting"),
           (["--plan", "--still", "1"], "--still is for fitting"),
           (["--plan", "--through-rolls", "--still-xy"], "--still-xy is for fitting"),
           (["--plan", "--fit-starts"], "--fit-starts is for fitting"),
           (["--plan", "--fit-start-xy"], "--fit-start-xy is for fitting"),
           (["--plan", "--push-cut", "1"], "--push-cut is for fitting"),
           (["--plan", "--window-ci", "100"], "--window-ci is for fitting"),
           ([str(tmp_path / "p"), "--push-cut", "6"], "--push-cut = 6.0 is outside the allowed range [0, 5] s"),
           ([str(tmp_path / "p"), "--window-ci", "-1"], "--window-ci")]
    for extra, msg in bad:
        capsys.readouterr()
        assert main(["calibrate", *extra, "--out", str(tmp_path / "q"), "--quiet"]) == 2
        assert msg in capsys.readouterr().err
    assert not (tmp_path / "q").exists()


@pytest.fixture(scope="module")
def tilted_short_plan(tmp_path_factory):
    """A dev robot (the nominal one with the first probed leg's gain 3 % fast, the prototype's sensor noise,
    seed 7: no prototype of any seed range) on a 12 s plan, and its fit problem with every window's
    measured start attitude tilted by 1 deg about each world axis (signs drawn with seed 3): a start
    error 2 x the fit's prior, as the rest-phase IMU makes now and then."""
    from echinus.calibration.logs import choose_windows
    from echinus.calibration.problem import Problem
    from echinus.calibration.report import _contact0
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig, write_run
    from echinus.eval.scoring import score_run
    from echinus.util.quat import quat_exp, quat_mul

    tmp = tmp_path_factory.mktemp("tilted")
    p = design.design(budget_s=12.0, threads=1)
    leg = next(s for s in p.segments if s.kind == "probe").legs[0]
    gains = np.ones(SPEC.n_legs)
    gains[leg] = 1.03
    fast = make_plant("nominal", RobotSpec(**{**SPEC.__dict__, "leg_speed": SPEC.leg_speed * 1.03}))
    fast.set_leg_gains(gains)  # as in test_fit_on_a_short_plan_recovers_a_perturbed_gain
    run = design.record(fast, p.gait(), SensorConfig().scaled(2.0), 7)
    cfg = RunConfig(controller="open", plant="nominal", seed=7, path=Route.preset("line"), timeout=p.duration + 1)
    write_run(tmp / "run", cfg, run, score_run(run, cfg.path, SPEC), {}, html=False, plot=False)
    log = load_run(tmp / "run")
    pb = Problem([log], choose_windows([log], p.window_s, p.windows + 10, roll_tilt=design.ROLL_TILT), _contact0(log),
                 1, still_xy=True)
    rng = np.random.default_rng(3)
    pb.starts = [(quat_mul(quat_exp(np.r_[math.radians(1.0) * rng.choice([-1.0, 1.0], 2), 0.0]), q), xy)
                 for q, xy in pb.starts]
    return pb, leg


@pytest.mark.parametrize("start_xy", [False, True], ids=["tilts", "tilts_and_xy"])
def test_start_tilt_jacobian_is_the_dense_one(tilted_short_plan, start_xy: bool) -> None:
    """The block-sparse columns of the start nuisances (one simulation per axis for all windows) equal
    the forward differences of one at a time: the windows are independent simulations."""
    from echinus.calibration.fit import STEP, CountingResidual, jacobian

    pb, _ = tilted_short_plan
    ev = CountingResidual(pb, None, fit_starts=True, start_xy=start_xy)
    th = np.zeros(ev.k + ev.starts)
    th[ev.k:] = 0.003  # away from zero, so the prior rows' columns are not the only thing that is right
    steps = np.full(len(th), STEP["start_tilt"])
    free = list(range(ev.k, len(th)))
    J = jacobian(ev, th, free, steps)
    pts = np.repeat(th[None], len(free) + 1, axis=0)
    for c, i in enumerate(free):
        pts[c + 1, i] += steps[i]
    r = ev.residuals(pts)
    dense = ((r[1:] - r[0]) / steps[free][:, None]).T
    assert len(pb.windows) >= 2 and J.shape == dense.shape
    np.testing.assert_array_equal(J, dense)  # the same simulations row for row: equal to the bit


def test_fitted_starts_recover_a_gain_a_tilted_start_hides(tilted_short_plan) -> None:
    """With the start attitudes 1 deg off, the fit of the fast leg's gain and k_n (the rest held at the
    truth) trades the gain for the start error; with the starts fitted as nuisances (prior 0.5 deg) the
    gain is found, closer to the truth and inside its interval."""
    from echinus.calibration.fit import fit, parse_hold

    pb, leg = tilted_short_plan
    hold = {"mu_s": 0.6, "imu_yaw_offset": 0.0, "imu_yaw_rate": SensorConfig().scaled(2.0).imu_yaw_drift,
            **parse_hold(",".join(f"leg_gain_{i}=1" for i in range(SPEC.n_legs) if i != leg))}
    plain = fit(pb, max_iter=6, hold=hold)
    fs = fit(pb, max_iter=6, hold=hold, fit_starts=True)
    e_plain, e_fs = abs(plain.params.gains[leg] - 1.03), abs(fs.params.gains[leg] - 1.03)
    assert fs.start_tilts.shape == (len(pb.windows), 2) and len(plain.start_tilts) == 0
    assert e_fs < 0.5 * e_plain and e_fs < 0.01
    lo, hi = fs.ci[f"leg_gain_{leg}"]
    assert lo <= 1.03 <= hi


def test_start_shift_moves_only_its_windows_camera_rows_by_the_shift(tilted_short_plan) -> None:
    """A window's start x-y shift (--fit-starts) on flat ground: the simulated motion is the same from a
    shifted start (translation invariance), so the residual changes only on that window's camera rows
    of that axis, by the shift over SIGMA_POS (the recorded path is taken relative to the shifted start),
    and by nothing on its attitude rows or on the other windows."""
    from echinus.calibration.fit import CountingResidual
    from echinus.calibration.problem import SIGMA_POS

    pb, _ = tilted_short_plan
    ev = CountingResidual(pb, None, fit_starts=True, start_xy=True)
    th = np.zeros((2, ev.k + ev.starts))
    d = 0.004  # [m]
    th[1, ev.k + 2] = d  # window 0, start_x
    r = ev.residuals(th)
    m = len(pb.row_window)
    diff = r[1, :m] - r[0, :m]
    own = pb.row_window == 0
    cam = np.zeros(m, dtype=bool)
    n_att = 3 * len(pb.att_k[0][pb.windows[0].start + pb.att_k[0] + 1 < pb.logs[0].ticks])
    start = int(np.flatnonzero(own)[0])
    cam[start + n_att:start + n_att + 2 * len(pb.cam_k[0]):2] = True  # x rows of window 0's camera block
    assert cam.sum() >= 10
    np.testing.assert_allclose(diff[cam], d / SIGMA_POS, rtol=0, atol=1e-6)
    np.testing.assert_allclose(diff[~cam], 0.0, rtol=0, atol=1e-6)
    assert r[1, m + 2] == pytest.approx(d / 0.01)  # its prior row: shift / START_XY_PRIOR
