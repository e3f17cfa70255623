"""The IMU-to-camera yaw alignment (echinus.control.yaw_align, yaw_align.hpp's YawAlign; docs/control.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import echinus as ec
from echinus.control.controller import ClosedLoopController
from echinus.control.loop import run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.control.yaw_align import YawAlign, YawAlignParams
from echinus.eval.runs import RunConfig
from echinus.eval.scoring import score_run
from echinus.sim.faults import CameraBlackout, Faults, ImuFrozen, YawMisalignment
from echinus.sim.plants import make_plant

SPEC = ec.RobotSpec.paper12()
H = SPEC.rest_height()


def _qz(a: float) -> np.ndarray:
    return np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
                     a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
                     a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
                     a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]])


def _roll(offset: float, turn: float = 0.0, frozen: bool = False, ticks: int = 3000) -> YawAlign:
    """A ball of radius H rolling without slip at 4 cm/s along a heading that turns at ``turn`` [rad/s],
    its IMU reading q_z(offset) q_true, the camera (no noise, no latency) every third 10 ms tick."""
    ya = YawAlign(YawAlignParams(enabled=True), H, 0.0, 0.01)
    q, p, th, step = np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(2), 0.3, 0.04 * 0.01
    q0 = _mul(_qz(offset), q)
    for k in range(ticks):
        t = k * 0.01
        ya.imu(q0 if frozen else _mul(_qz(offset), q))
        if k % 3 == 0:
            ya.frame(t, p, t, 0.01)
        a = step / H  # roll by a about the horizontal axis left of the heading: the centre moves by H a
        axis = np.array([-math.sin(th), math.cos(th), 0.0])
        q = _mul(np.array([math.cos(a / 2), *(math.sin(a / 2) * axis)]), q)
        p = p + step * np.array([math.cos(th), math.sin(th)])
        th += turn * 0.01
    return ya


@pytest.mark.parametrize("offset_deg", [30.0, -90.0, 170.0])
def test_pure_rolling_gives_the_offset_exactly(offset_deg: float) -> None:
    """Rolling without slip is what the odometry models: every window's angle is the offset (to rounding),
    on a straight run and on a curve (0.2 rad/s), past +-180 deg too."""
    for turn in (0.0, 0.2):
        ya = _roll(math.radians(offset_deg), turn)
        assert ya.used == ya.windows >= 6  # 1.2 m of travel in 0.15 m windows, every one agreeing
        assert ya.estimate is not None
        assert abs(math.remainder(ya.estimate - math.radians(offset_deg), 2 * math.pi)) < 1e-9  # [rad]


def test_a_frozen_imu_gives_no_measurement() -> None:
    """The camera moves, the odometry does not: the travels disagree (ratio gate), nothing is estimated."""
    ya = _roll(0.5, frozen=True)
    assert ya.windows >= 6 and ya.used == 0 and ya.estimate is None


def _line_run(offset_deg: float, align: bool, seed: int = 0, **kw: object) -> tuple[object, object]:
    path = Route.line(2.0)
    plant = make_plant("prototype", SPEC, seed=seed)
    ctl = ClosedLoopController(SPEC, path, yaw_align=YawAlignParams(enabled=align))
    faults = Faults([YawMisalignment(math.radians(offset_deg))]) if offset_deg else None
    sensors = SensorConfig().scaled(plant.noise_scale)
    run = run_closed_loop(plant, ctl, sensors, 150.0, seed, faults=faults, **kw)  # type: ignore[arg-type]
    return run, score_run(run, path, SPEC)


def test_closed_loop_recovers_a_known_offset() -> None:
    """Prototype seed 0, the 2 m line, the IMU 30 deg off: the final estimate is the offset plus the IMU's
    drift by then within 3 deg. The filter's steady-state std is about 1.7 deg (5 deg a window, a gain of
    ~0.2 from the 0.3 deg / sqrt(s) random walk at ~4 s a window); measured over 5 seeds x line and S at
    10, 30, 90 deg the largest error was 3.3 deg, seed 0 here 0.45 deg (studies/yaw_align_study.py)."""
    run, score = _line_run(30.0, True)
    assert run.outcome == "reached"
    assert run.yaw_estimate is not None and run.extra["yaw_used"] >= 8
    drift = SensorConfig().scaled(2.0).imu_yaw_drift * float(run.time[-1])  # the prototype's doubled drift
    err = math.degrees(math.remainder(float(run.yaw_estimate[-1]) - math.radians(30.0) - drift, 2 * math.pi))
    assert abs(err) < 3.0
    first = int(np.argmax(np.isfinite(run.yaw_estimate)))
    assert 0 < first < len(run.time) // 4  # after the first 0.15 m, well before the end
    assert np.all(np.isfinite(run.yaw_estimate[first:]))


def test_tracking_with_a_30_deg_offset_and_the_alignment_is_within_1_cm_of_healthy() -> None:
    """Measured (prototype seed 0, the 2 m line, mean cross-track): healthy without the alignment 2.44 cm,
    30 deg off without it 9.24 cm, with it 2.09 cm; over 5 seeds the largest excess over the same seed's
    healthy run was 0.96 cm (seed 4). Without the alignment the offset costs more than 5 cm."""
    _, healthy = _line_run(0.0, False)
    _, off = _line_run(30.0, False)
    _, on = _line_run(30.0, True)
    assert healthy.outcome == on.outcome == "reached"
    assert on.mean_cross_track < healthy.mean_cross_track + 0.01
    assert off.mean_cross_track > healthy.mean_cross_track + 0.05


def test_compiled_loop_equals_the_reference_with_the_alignment() -> None:
    """Bit-equal on every record and on the estimate, with the IMU 30 deg off, camera latency and dropouts
    (the prototype's sensors), a frozen IMU and a camera blackout while the estimator runs."""
    faults = Faults([YawMisalignment(math.radians(30.0)), ImuFrozen(6.0, 1.0), CameraBlackout(9.0, 2.0)])
    runs = []
    for fast in (True, False):
        plant = make_plant("prototype", SPEC, seed=3)
        ctl = ClosedLoopController(SPEC, Route.s_curve(0.6), yaw_align=YawAlignParams(enabled=True))
        runs.append(run_closed_loop(plant, ctl, SensorConfig().scaled(2.0), 25.0, 3, fast=fast, faults=faults))
    a, b = runs
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera",
                "yaw_estimate"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome and a.extra == b.extra and a.extra["yaw_used"] >= 2
    assert a.yaw_estimate is not None and np.isfinite(a.yaw_estimate[-1])


def test_off_is_the_loop_without_it() -> None:
    """enabled = false: no estimate and the law at the tracker's heading, exactly as before the estimator."""
    run, _ = _line_run(30.0, False)
    assert run.yaw_estimate is None and "yaw_used" not in run.extra


def test_yaw_align_table() -> None:
    cfg = RunConfig.from_dict({"yaw_align": {"enabled": False, "window": 0.2}})
    assert cfg.yaw_align == YawAlignParams(enabled=False, window=0.2)
    assert cfg.make_controller().yaw_align.window == 0.2
    assert cfg.to_dict()["yaw_align"]["enabled"] is False
    assert RunConfig.from_dict({}).yaw_align == YawAlignParams()  # the defaults.toml [yaw_align]
    for table, key in (({"enabled": "yes"}, "yaw_align.enabled"), ({"window": 0.0}, "yaw_align.window"),
                       ({"ratio_min": 1.5}, "yaw_align.ratio_min"), ({"noise_deg": float("nan")}, "noise_deg"),
                       ({"gain": 1.0}, "gain")):
        with pytest.raises(ec.ConfigError, match=key):
            RunConfig.from_dict({"yaw_align": table}, "run.toml")


def test_a_drive_without_align_is_refused_while_the_alignment_is_on() -> None:
    class Legs:  # a drive (engine's Drive interface) with tick and kick only
        def tick(self, q: object, heading: float, tick_dt: float, steps: int) -> np.ndarray:
            return np.zeros(SPEC.n_legs)

        def kick(self, duration: float) -> None:
            pass

    plant = make_plant("nominal", SPEC)
    with pytest.raises(ec.ConfigError, match="align"):
        run_closed_loop(plant, ClosedLoopController(SPEC, Route.line(1.0)), SensorConfig(), 1.0, drive=Legs())
    off = ClosedLoopController(SPEC, Route.line(1.0), yaw_align=YawAlignParams.off())
    assert run_closed_loop(plant, off, SensorConfig(), 0.5, drive=Legs()).outcome == "timeout"
