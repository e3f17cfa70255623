"""Faults as data (echinus.sim.faults): on the plant, in the sensor models, compiled == reference."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

import echinus as ec
from echinus.control.controller import ClosedLoopController
from echinus.control.gait import GaitParams
from echinus.control.loop import Run, run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.runs import RunConfig
from echinus.sim.faults import (
    CameraBlackout,
    Faults,
    ImuFrozen,
    ImuOutage,
    LegForceLimited,
    LegIntermittent,
    LegSlow,
    LegStuck,
    YawMisalignment,
)
from echinus.sim.plants import make_plant
from echinus.sim.scenario import Scenario

SPEC = ec.RobotSpec.paper12()
ALL = Faults([LegStuck(2, at=3.0), LegIntermittent(5, 2.0, 0.5), LegForceLimited(7, 10.0), LegSlow(9, 0.5),
              ImuFrozen(4.0, 1.0), ImuOutage(8.0, 1.0), CameraBlackout(5.0, 3.0), YawMisalignment(0.05)])


def _run(faults: Faults | None, fast: bool = True, plant: str = "prototype", gait: GaitParams | None = None,
         sensors: SensorConfig | None = None, timeout: float = 20.0, seed: int = 1) -> Run:
    p = make_plant(plant, SPEC, seed=seed)
    ctl = ClosedLoopController(SPEC, Route.preset("line"), gait or GaitParams())
    return run_closed_loop(p, ctl, sensors or SensorConfig().scaled(2.0), timeout, seed=seed, fast=fast,
                           faults=faults)


@pytest.mark.parametrize("dead_stalls", [0, 2])
def test_compiled_loop_equals_reference_with_every_fault(dead_stalls: int) -> None:
    """Every fault at once, and the law's dead-leg detection on and off: the compiled loop and the Python
    reference give bit-equal records (the same operations on the same draws)."""
    g = GaitParams(dead_stalls=dead_stalls)
    a, b = _run(ALL, True, gait=g), _run(ALL, False, gait=g)
    assert a.outcome == b.outcome
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    np.testing.assert_array_equal(a.camera, b.camera)


def test_leg_faults_act_on_the_plant() -> None:
    r = _run(ALL, sensors=SensorConfig.ideal())
    t, L = r.time, r.leg_lengths
    after = t > 3.0 + 0.02
    assert np.ptp(L[after, 2]) == 0.0  # stuck from 3 s: not a micrometre of motion
    assert np.ptp(L[t < 3.0, 2]) > 0.0
    # intermittent leg 5 (period 2 s, duty 0.5): still in every second half-period
    off = (np.fmod(t, 2.0) > 1.02) & (np.fmod(t, 2.0) < 1.98)
    for k in range(10):
        m = off & (t > 2 * k) & (t < 2 * k + 2)
        if m.sum() > 2:
            assert np.ptp(L[m, 5]) == 0.0
    # the slow leg 9 moves at half its commanded rate (the prototype's gain ~1 +- 2 %) where it is free
    rate = np.abs(np.diff(L[:, 9])) / np.diff(t)
    moving = rate > 1e-6
    full = SPEC.leg_speed * make_plant("prototype", SPEC, seed=1).leg_gains[9]
    assert np.median(rate[moving]) == pytest.approx(0.5 * full, rel=1e-6)


def test_world_leg_fault_state_and_healthy_default_is_bit_identical() -> None:
    w = make_plant("nominal", SPEC)
    assert np.all(w._w.leg_fault_gains == 1.0) and np.all(w._w.leg_force_limits == SPEC.force_limit)
    a = _run(None, sensors=SensorConfig.ideal())
    b = _run(Faults([LegSlow(0, 1.0), LegForceLimited(1, SPEC.force_limit)]), sensors=SensorConfig.ideal())
    np.testing.assert_array_equal(a.position, b.position)  # x 1.0 and the same limit change nothing
    with pytest.raises(ec.ConfigError, match="leg"):
        w.set_leg_fault(12, 0.0, 1.0)
    with pytest.raises(ec.ConfigError, match="factor"):
        w.set_leg_fault(0, 1.5, 1.0)


def test_force_limited_leg_cannot_lift_the_robot() -> None:
    """A leg limited to 1 N (the robot weighs 17.9 N) stalls under load: pushing legs only extend in the air."""
    ok, weak = (_run(Faults([LegForceLimited(leg, 1.0) for leg in range(12)]) if w else None,
                     sensors=SensorConfig.ideal(), timeout=10.0) for w in (False, True))
    assert np.ptp(weak.position[:, 0]) < 0.2 * np.ptp(ok.position[:, 0])


def test_sensor_faults() -> None:
    ideal = SensorConfig.ideal()
    r = _run(Faults([CameraBlackout(2.0, 3.0), ImuFrozen(6.0, 1.0), ImuOutage(8.0, 2.0), YawMisalignment(0.1)]),
             sensors=ideal, timeout=12.0)
    t = np.arange(len(r.time)) * r.tick_period  # each tick's start, as the loop computes it
    seen = ~np.isnan(r.camera[:, 0])
    assert not np.any(seen[(t >= 2.0 + 1e-9) & (t < 5.0 - 1e-9)])  # latency 0 (ideal): none in the window
    assert np.any(seen[(t > 5.0) & (t < 6.0)])
    fr = (t >= 6.0) & (t < 7.0)
    assert np.ptp(r.imu[fr], axis=0).max() == 0.0  # frozen: the same reading
    out = (t >= 8.0) & (t < 10.0)
    stop = out & (t - 8.0 >= 0.1)
    assert np.all(r.commands[stop] == 0.0) and abs(int(stop.sum()) - 190) <= 1  # legs stopped after the failsafe
    assert np.all(r.commands[out & ~stop] != 0.0) and abs(int((out & ~stop).sum()) - 10) <= 1  # ... not before
    # yaw misalignment: the reading at a tick's start is the attitude at the end of the tick before,
    # turned by 0.1 rad about world z (ideal sensors otherwise)
    from echinus.util.quat import quat_mul

    qz = np.array([math.cos(0.05), 0.0, 0.0, math.sin(0.05)])
    want = np.array([quat_mul(qz, x) for x in r.orientation[:-1]])
    ok = ~(fr[1:] | out[1:])
    np.testing.assert_allclose(r.imu[1:][ok], want[ok], atol=1e-12)


def test_faults_table_in_run_and_scenario_files() -> None:
    table = {"legs": [{"leg": 3, "kind": "stuck", "at": 10.0}, {"leg": 5, "kind": "slow", "gain": 0.5},
                      {"leg": 1, "kind": "force", "force": 10.0},
                      {"leg": 2, "kind": "intermittent", "period": 2.0, "duty": 0.5}],
             "imu": [{"kind": "outage", "start": 5.0, "duration": 1.0}, {"kind": "frozen", "start": 9, "duration": 2}],
             "camera": [{"start": 20.0, "duration": 3.0}], "yaw_misalignment_deg": 2.0}
    cfg = RunConfig.from_dict({"faults": table, "run": {"plant": "nominal"}}, "run.toml")
    assert len(cfg.faults.items) == 8
    assert cfg.to_dict()["faults"]["yaw_misalignment_deg"] == pytest.approx(2.0)
    again = RunConfig.from_dict({"faults": cfg.to_dict()["faults"]}, "again.toml")
    assert again.faults.to_dict() == cfg.faults.to_dict()
    bad: list[tuple[dict[str, Any], str]] = [
        ({"legs": [{"leg": 12, "kind": "stuck"}]}, "leg = 12"),
        ({"legs": [{"leg": 1, "kind": "broken"}]}, "kind = 'broken'"),
        ({"legs": [{"leg": 1, "kind": "slow", "gain": 2.0}]}, "gain"),
        ({"legs": [{"leg": 1, "kind": "stuck", "force": 2.0}]}, "force"),
        ({"imu": [{"kind": "outage", "start": 1.0, "duration": -1.0}]}, "duration"),
        ({"camera": {"start": 1.0}}, "array of tables"),
        ({"yaw_misalignment_deg": 400.0}, "yaw_misalignment"),
        ({"wheels": []}, "wheels"),
    ]
    for t, key in bad:
        with pytest.raises(ec.ConfigError, match="run.toml") as e:
            RunConfig.from_dict({"faults": t}, "run.toml")
        assert key in str(e.value)
    with pytest.raises(ec.ConfigError, match="controller = 'closed'"):
        RunConfig.from_dict({"faults": {"legs": [{"leg": 1, "kind": "stuck"}]}, "run": {"controller": "open"}}, "r")
    with pytest.raises(ec.ConfigError, match="plant = 'sil'"):
        RunConfig.from_dict({"faults": {"imu": [{"kind": "outage", "start": 1, "duration": 1}]},
                             "run": {"plant": "sil"}}, "r")
    # a scenario: leg faults from t = 0 act on the world; sensor faults are refused
    sc = Scenario.from_dict({"faults": {"legs": [{"leg": 0, "kind": "stuck"}]}, "sim": {"duration": 0.1}}, "sc.toml")
    w = sc.world()
    assert w._w.leg_fault_gains[0] == 0.0
    with pytest.raises(ec.ConfigError, match="sc.toml.*passive simulation"):
        Scenario.from_dict({"faults": {"camera": [{"start": 0, "duration": 1}]}}, "sc.toml")


def test_mujoco_plant_honours_a_stuck_leg() -> None:
    pytest.importorskip("mujoco")
    r = _run(Faults([LegStuck(4, at=1.0)]), plant="mujoco", sensors=SensorConfig.ideal(), timeout=4.0)
    after = r.time > 1.05
    assert np.ptp(r.leg_lengths[after, 4]) < 1e-3  # the servo holds it (MuJoCo: a velocity servo, not exact)
    assert np.ptp(r.leg_lengths[r.time < 1.0, 4]) > 1e-3 or np.ptp(r.leg_lengths[after, 0]) > 1e-3
