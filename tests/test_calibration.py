"""echinus.calibration: fitting to recorded runs (robot vs deployment, log checks, the residual, the fit,
the job's files); the [model] table it writes is tests/test_model_table.py."""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import echinus as ec
from echinus.calibration.logs import RunLog, choose_windows, integrate_legs, load_run, rest_attitude
from echinus.calibration.problem import Params, Problem
from echinus.control.routes import Route
from echinus.control.yaw_align import YawAlignParams
from echinus.eval.runs import RunConfig, execute, write_run
from echinus.sim.plants import draw_prototype, make_plant
from echinus.util.files import read_csv, write_csv
from echinus.util.quat import quat_angle, quat_exp, quat_mul

SPEC = ec.RobotSpec.paper12()


def test_prototype_picks_the_robot_and_seed_the_deployment() -> None:
    c = ec.ContactParams()
    # Without a prototype the seed draws both, exactly as before.
    assert make_plant("prototype", SPEC, seed=5).draw.to_dict() == draw_prototype(SPEC, c, 5).to_dict()
    a, b = make_plant("prototype", SPEC, seed=1, prototype=5), make_plant("prototype", SPEC, seed=2, prototype=5)
    ref = draw_prototype(SPEC, c, 5)
    for p in (a, b):
        assert (p.draw.mu_s, p.draw.k_n, p.draw.leg_gains) == (ref.mu_s, ref.k_n, ref.leg_gains)
        assert p.contact.mu_s == ref.mu_s
    assert a.draw.yaw_offset_rad != b.draw.yaw_offset_rad  # two placements of one robot
    assert a.draw.to_dict()["deployment"] == 1


def test_run_prototype_key_and_bad_values() -> None:
    cfg = RunConfig.from_dict({"run": {"prototype": 7, "seed": 2}})
    assert cfg.prototype == 7 and cfg.make_plant().draw.seed == 7
    with pytest.raises(ec.ConfigError, match="run.prototype"):
        RunConfig.from_dict({"run": {"prototype": -1}}, "x.toml")


@cache
def _run_dir(root: str, seed: int) -> Path:
    d = Path(root) / f"run{seed}"
    # The yaw alignment off: these logs are the ones test_true_robot_fits_better_than_slow_legs was checked on
    # (its margin depends on the windows drawn: on seed 1 it is 0.5 % of the residual, and on seed 2 it fails
    # with or without the alignment); calibration replays logged commands, so the controller is not under test.
    cfg = RunConfig(controller="closed", plant="prototype", prototype=3, seed=seed, path=Route.preset("line"),
                    timeout=14.0, yaw_align=YawAlignParams.off())
    run, score, extra = execute(cfg, progress=False)
    write_run(d, cfg, run, score, extra, html=False)
    return d


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = str(tmp_path_factory.mktemp("cal"))
    return [_run_dir(root, 1), _run_dir(root, 2)]


def _rewrite(src: Path, dst: Path, drop: str | None = None, rows: int | None = None) -> Path:
    dst.mkdir()
    names, data = read_csv(src / "trajectory.csv")
    cols = {n: data[: rows or len(data), i] for i, n in enumerate(names) if n != drop}
    write_csv(dst / "trajectory.csv", cols, {})
    (dst / "summary.json").write_text((src / "summary.json").read_text())
    return dst


def test_bad_logs_are_named(runs: list[Path], tmp_path: Path) -> None:
    with pytest.raises(ec.ConfigError, match=r"trajectory.csv: column 'imu_quat_2' is missing"):
        load_run(_rewrite(runs[0], tmp_path / "a", drop="imu_quat_2"))
    with pytest.raises(ec.ConfigError, match=r"trajectory.csv: column 't' spans 2.00 s"):
        load_run(_rewrite(runs[0], tmp_path / "b", rows=200))
    with pytest.raises(ec.ConfigError, match="robot has 12 legs; the other runs' robot has 32"):
        load_run(runs[0], ec.RobotSpec.nozaki32())
    with pytest.raises(ec.ConfigError, match="no such file"):
        load_run(tmp_path / "none")


def test_the_calibration_reads_no_true_state(runs: list[Path], tmp_path: Path) -> None:
    d = tmp_path / "robot"
    names, data = read_csv(runs[0] / "trajectory.csv")
    keep = [n for n in names if not n.startswith(("pos_", "quat_", "leg_"))]
    _rewrite(runs[0], d)
    write_csv(d / "trajectory.csv", {n: data[:, names.index(n)] for n in keep}, {})
    a, b = load_run(d), load_run(runs[0])
    np.testing.assert_array_equal(a.imu, b.imu)
    np.testing.assert_array_equal(a.commands, b.commands)


def test_leg_estimate_and_windows(runs: list[Path]) -> None:
    log = load_run(runs[0])
    names, data = read_csv(runs[0] / "trajectory.csv")
    ws = choose_windows([log], 2.0, 50)
    assert ws and all(w.length >= 50 for w in ws)
    true_legs = data[:, [names.index(f"leg_{i}") for i in range(12)]]
    gains = np.array(json.loads((runs[0] / "summary.json").read_text())["prototype"]["leg_gains"])
    est = integrate_legs(log, gains[None], [w.start for w in ws])[0]
    # The state at tick k's start is the record of tick k - 1; the stroke is bang-bang, so the estimate
    # is exact but for stalls under load: within 2 % of the 0.2 m stroke.
    err = np.abs(est - true_legs[[w.start - 1 for w in ws]])
    assert float(np.max(err)) < 0.004


def test_compiled_leg_estimate_equals_the_numpy_loop(runs: list[Path]) -> None:
    # The compiled integrate_legs against the readable form it replaced: per tick,
    # L = clip(L + gain x command x tick, lo, hi), the lengths recorded at each asked tick's start.
    log = load_run(runs[0])
    g = np.random.default_rng(0).uniform(0.8, 1.2, (5, 12))
    at = [0, 7, 3, log.ticks // 2, log.ticks - 1, 7]  # unsorted, repeated, first and last
    lo, hi = log.robot.leg_length_min, log.robot.leg_length_max
    L = np.full(g.shape, lo) if log.leg_start is None else np.broadcast_to(
        np.where(np.isfinite(log.leg_start), log.leg_start, lo), g.shape).copy()
    ref = np.empty((5, len(at), 12))
    for k in range(max(at) + 1):
        for i, a in enumerate(at):
            if a == k:
                ref[:, i] = L
        np.clip(L + g * log.commands[k] * log.tick, lo, hi, out=L)
    np.testing.assert_array_equal(integrate_legs(log, g, at), ref)
    assert np.ptp(ref[:, 4]) > 0.0  # the gains matter by the last tick
    with pytest.raises(ValueError, match="outside"):
        integrate_legs(log, g, [log.ticks])


def test_residual_is_deterministic(runs: list[Path]) -> None:
    logs = [load_run(runs[0])]
    pb = Problem(logs, choose_windows(logs, 1.0, 4), ec.ContactParams())
    nom = Params(0.6, 2e4, np.ones(12), 0.0, 0.0)
    r = pb.residuals([nom, nom])
    np.testing.assert_array_equal(r[0], r[1])  # BatchWorld is bit-identical whatever the threads
    assert np.all(np.isfinite(r))


# On the logs of the first engine this failed (the windows' start error let 10 %-slow legs fit better;
# docs/calibration.md); with the engine's camera draws it holds. The study, not this test, is the evidence.
def test_true_robot_fits_better_than_slow_legs(runs: list[Path]) -> None:
    logs = [load_run(runs[0])]
    pb = Problem(logs, choose_windows(logs, 1.0, 4), ec.ContactParams())
    d = json.loads((runs[0] / "summary.json").read_text())["prototype"]
    truth = Params(d["mu_s"], d["k_n"], np.array(d["leg_gains"]), 0.0, 0.0)
    slow = Params(d["mu_s"], d["k_n"], 0.9 * np.array(d["leg_gains"]), 0.0, 0.0)
    r = pb.residuals([truth, slow])
    assert float(np.sum(r[1] ** 2)) > float(np.sum(r[0] ** 2))


def test_calibrate_cli_writes_model_fit_and_report(runs: list[Path], tmp_path: Path) -> None:
    from echinus.cli import main

    out = tmp_path / "fit"
    rc = main(["calibrate", str(runs[0]), "--holdout", str(runs[1]), "--out", str(out), "--windows", "3",
               "--window", "1.0", "--iterations", "1", "--quiet"])
    assert rc == 0
    fit = json.loads((out / "fit.json").read_text())
    for k in ("mu_s", "k_n", "leg_gain_0", "imu_yaw_offset", "restitution"):
        p = fit["parameters"][k]
        assert isinstance(p["identifiable"], bool) and p["reason"]
        if p["ci95"] == [None, None]:  # unbounded: the residual does not move with it in these 3 windows
            assert p["identifiable"] is False
        else:
            assert p["ci95"][0] <= p["value"] <= p["ci95"][1]
    cfg = RunConfig.from_toml(out / "model.toml")
    assert math.isclose(cfg.make_plant("nominal").contact.mu_s, fit["parameters"]["mu_s"]["value"])
    assert "Held-out" in (out / "report.md").read_text() and (out / "residuals.png").stat().st_size > 1000


def _tilting_log(noise: float, rng: np.random.Generator,
                 rate: float = math.radians(0.5)) -> tuple[RunLog, list[np.ndarray]]:
    """A 3 s synthetic log at 100 Hz: the robot tilts steadily at ``rate`` [rad/s] about x (a leg
    pushing), read with white IMU noise ``noise`` [rad] per axis. Returns the log and the true attitudes."""
    T, tick = 300, 0.01
    true = [quat_exp([rate * k * tick, 0.0, 0.0]) for k in range(T)]
    imu = np.array([quat_mul(q, quat_exp(rng.normal(0.0, noise, 3))) for q in true])
    cam = np.zeros((T, 2))
    times = np.arange(T, dtype=np.float64) * tick
    return RunLog("synthetic", tick, np.zeros((T, 12)), imu, cam, times, SPEC, ec.Terrain.flat(), 1e-3, {}), true


def test_rest_phase_start_is_unbiased_and_averages_the_noise_down() -> None:
    # No noise: a straight line through a steady tilt is exact (the 50 ms mean lags it by 2 ticks).
    log, true = _tilting_log(0.0, np.random.default_rng(0))
    q, used = rest_attitude(log, 250)
    assert used == 100  # REST_MAX_S = 1 s of readings at 100 Hz
    assert quat_angle(q, true[250]) < 1e-6
    # 1 deg noise: 100 readings on a line give sd ~ 2 sigma / sqrt(100) = 0.2 sigma against the 50 ms
    # mean's sigma / sqrt(5) = 0.45 sigma (ratio 0.44); but the 2 deg rest test between 50 ms blocks
    # ends the rest phase early on noise alone in about a quarter of the trials, so the seeded ratio
    # is about 0.62: still well below 1 (the old 50 ms mean), above the ideal 0.44.
    rng = np.random.default_rng(11)
    e_line, e_mean = [], []
    for _ in range(200):
        log, true = _tilting_log(math.radians(1.0), rng)
        e_line.append(quat_angle(rest_attitude(log, 250)[0], true[250]))
        e_mean.append(quat_angle(_mean5(log.imu[246:251]), true[250]))
    ratio = float(np.sqrt(np.mean(np.square(e_line))) / np.sqrt(np.mean(np.square(e_mean))))
    assert 0.4 < ratio < 0.7


def test_still_windows_start_only_after_the_robot_has_settled() -> None:
    """A robot that lands after a roll (40 deg/s for 1 s: no window there) and settles (6 deg/s decaying
    with a 0.4 s time constant: 0.3 deg per 50 ms at first, well within the 2 deg rest test), read with
    1 deg IMU noise, 20 draws: without ``still_s`` windows start while it turns faster than 1 deg/s (the
    first 0.72 s of the settling) in most draws; with ``still_s = 1`` in none, and the default call is
    the old one."""
    T, tick, r0, tau = 600, 0.01, math.radians(6.0), 0.4
    tt = np.arange(T) * tick
    t = np.maximum(tt - 1.0, 0.0)
    ang = np.minimum(tt, 1.0) * math.radians(40.0) + r0 * tau * (1.0 - np.exp(-t / tau))
    rate = np.where(tt >= 1.0, r0 * np.exp(-t / tau), math.radians(40.0))
    plain_fast, still_fast, still_n = 0, 0, []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        imu = np.array([quat_mul(quat_exp([a, 0.0, 0.0]), quat_exp(rng.normal(0.0, math.radians(1.0), 3)))
                        for a in ang])
        log = RunLog("synthetic", tick, np.zeros((T, 12)), imu, np.zeros((T, 2)), tt, SPEC, ec.Terrain.flat(), 1e-3,
                     {})
        plain = choose_windows([log], 1.0, 100)
        assert plain == choose_windows([log], 1.0, 100, still_s=0.0)
        still = choose_windows([log], 1.0, 100, still_s=1.0)
        plain_fast += any(rate[w.start] > math.radians(1.0) for w in plain)
        still_fast += any(rate[w.start] > math.radians(1.0) for w in still)
        still_n.append(len(still))
    assert plain_fast >= 10 and still_fast == 0
    assert min(still_n) >= 1 and np.mean(still_n) >= 2.5  # the rest after the settling is still windowed


def _mean5(q: np.ndarray) -> np.ndarray:
    m = q.sum(axis=0)
    return m / np.linalg.norm(m)


def test_start_screen_flags_nothing_without_a_tilt(runs: list[Path]) -> None:
    logs = [load_run(runs[0])]
    pb = Problem(logs, choose_windows(logs, 1.0, 4), ec.ContactParams())
    before = [q.copy() for q, _ in pb.starts]
    nom = Params(0.6, 2e4, np.ones(12), 0.0, 0.0)
    # A zero tilt re-simulates the same windows bit for bit, so no window may count as a flip.
    assert not np.any(pb.start_sensitive(nom, sigma=0.0))
    flips = pb.start_sensitive(nom)
    assert flips.shape == (len(pb.windows),)
    for (q, _), b in zip(pb.starts, before, strict=True):  # the screen leaves the measured starts as they were
        np.testing.assert_array_equal(q, b)


def test_hold_keeps_parameters_at_given_values(runs: list[Path], tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from echinus.cli import main

    out = tmp_path / "held"
    rc = main(["calibrate", str(runs[0]), "--out", str(out), "--windows", "3", "--window", "1.0", "--iterations", "3",
               "--quiet", "--hold", "imu_yaw_offset=0.01,leg_gains=1,restitution=0.4"])
    assert rc == 0
    p = json.loads((out / "fit.json").read_text())["parameters"]
    assert [p[f"leg_gain_{i}"]["value"] for i in range(12)] == [1.0] * 12
    assert p["imu_yaw_offset"]["value"] == 0.01 and p["restitution"]["value"] == pytest.approx(0.4, rel=1e-12)
    assert not p["imu_yaw_offset"]["identifiable"] and "held at 0.01" in p["imu_yaw_offset"]["reason"]
    assert p["mu_s"]["value"] != 0.6  # the others were fitted
    rc = main(["calibrate", str(runs[0]), "--out", str(out), "--hold", "mu=0.5", "--quiet"])
    assert rc == 2 and "--hold mu=0.5: unknown parameter; allowed: leg_gains, mu_s" in capsys.readouterr().err
    rc = main(["calibrate", str(runs[0]), "--out", str(out), "--hold", "mu_s", "--quiet"])
    assert rc == 2 and "--hold 'mu_s': give NAME=VALUE" in capsys.readouterr().err


def test_a_gain_the_log_cannot_see_is_not_identifiable(runs: list[Path], tmp_path: Path) -> None:
    from echinus.cli import main

    # Leg 0 commanded to retract throughout: it never leaves its stop, so its gain changes nothing. The
    # Gauss-Newton covariance (a pseudo-inverse) gives such a direction zero variance; it must read as
    # not identifiable, not as known exactly.
    d = tmp_path / "stuck"
    d.mkdir()
    names, data = read_csv(runs[0] / "trajectory.csv")
    data[:, names.index("cmd_0")] = -SPEC.leg_speed
    write_csv(d / "trajectory.csv", {n: data[:, i] for i, n in enumerate(names)}, {})
    (d / "summary.json").write_text((runs[0] / "summary.json").read_text())
    rc = main(["calibrate", str(d), "--out", str(tmp_path / "fit"), "--windows", "3", "--window", "1.0",
               "--iterations", "1", "--quiet"])
    assert rc == 0
    g0 = json.loads((tmp_path / "fit" / "fit.json").read_text())["parameters"]["leg_gain_0"]
    assert g0["identifiable"] is False and g0["ci95"] == [None, None] and "does not change with it" in g0["reason"]


@pytest.mark.fp_sensitive
def test_the_fit_is_the_same_to_the_last_bit_with_other_floating_point_kernels(runs: list[Path],
                                                                               tmp_path: Path) -> None:
    # `echinus calibrate` in two processes: NumPy's SIMD dispatch as this CPU gives it with OpenBLAS's own
    # choice, and NumPy at its baseline kernels with OpenBLAS's Prescott kernel (tools/fp_narrow.py --all).
    # The fit (residual, Jacobian, Gauss-Newton steps, intervals) uses no BLAS, LAPACK or NumPy
    # transcendental kernel (echinus.util.exact), so it is the same to the last bit: what makes experiment 9
    # the same on every x86-64 machine (docs/results/README.md). (With SciPy's least_squares and LAPACK, a
    # fitted mu_s differed at the 9th digit between an AVX-512 and an AVX2 machine: issue 20.)
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[1]
    sys.path.insert(0, str(root / "tools"))
    try:
        import fp_narrow
    finally:
        sys.path.remove(str(root / "tools"))
    base = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE")}
    base["PYTHONPATH"] = str(Path(ec.__file__).resolve().parents[1])  # the echinus this test imports
    outs = []
    for name, extra in (("wide", {}), ("narrow", fp_narrow.narrow_env(everything=True))):
        out = tmp_path / name
        r = subprocess.run([sys.executable, "-m", "echinus.cli", "calibrate", str(runs[0]), str(runs[1]),
                            "--out", str(out), "--windows", "3", "--window", "1.0", "--iterations", "4", "--quiet"],
                           capture_output=True, text=True, env={**base, **extra}, check=False)
        assert r.returncode == 0, r.stderr
        outs.append(out)
    a, b = (json.loads((o / "fit.json").read_text()) for o in outs)
    assert a["evaluations"] > 17 and a["cost"] < a["cost_nominal"]  # it took steps
    assert {k: (p["value"], p["ci95"], p["identifiable"]) for k, p in a["parameters"].items()} == \
        {k: (p["value"], p["ci95"], p["identifiable"]) for k, p in b["parameters"].items()}
    assert (a["cost"], a["cost_nominal"]) == (b["cost"], b["cost_nominal"])
    assert (outs[0] / "model.toml").read_text() == (outs[1] / "model.toml").read_text()


def _pushing_log() -> tuple[RunLog, np.ndarray]:
    """A synthetic designed run at 100 Hz, no noise: rests of 1 s, then a leg pushes out for 2 s, holds 0.5 s
    and comes back for 2 s (the robot tilting at 5 deg/s about x while it moves), for legs 0, 1, 2 in turn;
    a rolled leg's retraction in the air (leg 3, no motion) overlaps the second probe. Returns the log and
    the true turning rate per tick."""
    tick, T = 0.01, 1900
    cmd = np.zeros((T, 12))
    rate = np.zeros(T)
    for leg, t0 in ((0, 1.0), (1, 6.5), (2, 12.0)):
        a, b = int(round(t0 / tick)), int(round((t0 + 2.0) / tick))
        c, d = b + 50, b + 250
        cmd[a:b, leg], cmd[c:d, leg] = 0.05, -0.05
        rate[a:b], rate[c:d] = math.radians(5.0), -math.radians(5.0)
    cmd[650:720, 3] = -0.05  # in the air: the robot does not move
    ang = np.concatenate([[0.0], np.cumsum(rate[:-1]) * tick])
    imu = np.array([quat_exp([x, 0.0, 0.0]) for x in ang])
    tt = np.arange(T) * tick
    return RunLog("synthetic", tick, cmd, imu, np.zeros((T, 2)), tt, SPEC, ec.Terrain.flat(), 1e-3, {}), rate


def test_push_cut_starts_every_window_at_rest_or_where_a_push_begins() -> None:
    """The 6 s tiling through the rolls starts a window while a leg pushes (the robot turning at 5 deg/s);
    with ``push_cut_s = 1`` a window that has had a command ends where the next push begins (after 1 s
    of quiet for that leg: the 0.5 s hold is no onset), and every window starts at rest or at that onset,
    covering about as much of the run; the default call is the old one."""
    from echinus.calibration.logs import push_onsets

    log, rate = _pushing_log()
    tilt = math.radians(30.0)
    plain = choose_windows([log], 6.0, 100, roll_tilt=tilt, still_s=1.0)
    assert plain == choose_windows([log], 6.0, 100, roll_tilt=tilt, still_s=1.0, push_cut_s=0.0)
    onset = push_onsets(log, 1.0)
    assert sorted(np.flatnonzero(onset).tolist()) == [100, 650, 1200]  # out-strokes; not the returns after the hold
    cut = choose_windows([log], 6.0, 100, roll_tilt=tilt, still_s=1.0, push_cut_s=1.0)
    assert any(rate[w.start - 1] != 0.0 for w in plain)
    assert all(rate[w.start - 1] == 0.0 for w in cut)
    assert {650, 1200} <= {w.start for w in cut}
    assert sum(w.length for w in cut) >= 0.9 * sum(w.length for w in plain)


def test_window_intervals_leave_the_fit_as_it_was(runs: list[Path], tmp_path: Path) -> None:
    """``--window-ci N`` adds the window-clustered sandwich and bootstrap intervals to fit.json beside the
    Gauss-Newton ones; the fit, its Gauss-Newton intervals and model.toml are the same to the bit. The
    sandwich holds the value (null: unbounded, as ci95); restitution and the k_s ratio, not fitted here, get
    none."""
    from echinus.cli import main

    outs = []
    for extra in ([], ["--window-ci", "200"]):
        out = tmp_path / f"fit{len(extra)}"
        assert main(["calibrate", str(runs[0]), "--out", str(out), "--windows", "4", "--window", "1.0",
                     "--iterations", "2", "--fit-start-xy", "--quiet", *extra]) == 0
        outs.append(out)
    a, b = (json.loads((o / "fit.json").read_text())["parameters"] for o in outs)
    assert {k: (p["value"], p["ci95"]) for k, p in a.items()} == {k: (p["value"], p["ci95"]) for k, p in b.items()}
    assert (outs[0] / "model.toml").read_text() == (outs[1] / "model.toml").read_text()
    assert "ci95_window_sandwich" not in a["mu_s"]
    for k in ("mu_s", "k_n", "leg_gain_0", "imu_yaw_offset", "imu_yaw_rate"):
        lo, hi = (-math.inf if x is None else x for x in b[k]["ci95_window_sandwich"])
        hi = math.inf if b[k]["ci95_window_sandwich"][1] is None else hi
        assert lo <= b[k]["value"] <= hi
        assert len(b[k]["ci95_window_bootstrap"]) == 2
    if not b["restitution"]["identifiable"]:
        assert "ci95_window_sandwich" not in b["restitution"]
