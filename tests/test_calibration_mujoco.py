"""studies/calibration_mujoco.py: the out-of-class study's pieces (fit specs, placements, the held-out
metric on a MuJoCo run). The study itself is measured in docs/calibration.md, not here."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

import echinus as ec
from echinus.calibration.problem import Params
from echinus.control.sensors import SensorConfig
from echinus.sim.plants import draw_prototype
from study_loader import load_study

cm = load_study("calibration_mujoco")


def test_fit_specs_and_holds() -> None:
    assert cm.parse_fit("1-2") == ("cal_12", [1, 2], {})
    name, seeds, hold = cm.parse_fit("1-2-3:yaw+gains")
    assert (name, seeds) == ("cal_123_yaw_gains", [1, 2, 3])
    assert hold == {"imu_yaw_offset": 0.0, "imu_yaw_rate": SensorConfig().imu_yaw_drift, "leg_gains": 1.0}
    with pytest.raises(SystemExit, match="hold 'mu' is unknown"):
        cm.parse_fit("1-2:mu")


def test_placements_are_the_prototype_deployments() -> None:
    # deployment d > 0 of the MuJoCo study is placed as deployment d of any prototype robot
    assert cm.placement_yaw(0) == 0.0
    spec, c = ec.RobotSpec.paper12(), ec.ContactParams()
    for d in (1, 2, 7):
        assert cm.placement_yaw(d) == draw_prototype(spec, c, 123, deployment=d).yaw_offset_rad
    from echinus.control.gaitfile import GaitFile

    g = GaitFile(spec, 0.01, np.zeros((1, 12)), np.full((1, 12), spec.leg_length_min),
                 {"position": [0.0, 0.0, 0.17], "orientation": [1.0, 0.0, 0.0, 0.0]}, {})
    q = cm._placed(g, math.radians(10.0))["orientation"]
    assert math.degrees(2.0 * math.atan2(q[3], q[0])) == pytest.approx(10.0)


@pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="MuJoCo not installed")
def test_heldout_metric_prefers_the_nominal_model_over_slow_legs_or_soft_ground(tmp_path: Path) -> None:
    from echinus.control.routes import Route
    from echinus.eval.runs import RunConfig, execute, write_run

    d = tmp_path / "mj"
    cfg = RunConfig(controller="closed", plant="mujoco", seed=5, path=Route.preset("line"))  # the study's held-out run
    run, score, extra = execute(cfg, progress=False)
    write_run(d, cfg, run, score, extra, html=False)
    models = {"nominal": Params(0.6, 2e4, np.ones(12), 0.0, 0.0),
              "slow": Params(0.6, 2e4, np.full(12, 0.9), 0.0, 0.0), "soft": Params(0.6, 5e3, np.ones(12), 0.0, 0.0)}
    row = cm.heldout([d], models, 2.0, 40)["mj"]
    assert row["windows"] >= 10 and row["windows_screened"] <= row["windows"]
    # MuJoCo maps ContactParams() one to one (docs/cross-check.md: rolling rates within 1.5 %): legs 10 %
    # slow or a quarter of the stiffness predict the recorded windows worse (measured robust cost 10187
    # against 12258 and 32377). Friction is not in this test: mu_s = 0.3 predicts these windows *better*
    # (4530), and on echinus's own runs as well as the true 0.6 (docs/calibration.md).
    c = {k: v["robust_cost"] for k, v in row["all"].items()}
    assert c["nominal"] < c["slow"] and c["nominal"] < c["soft"]
