"""echinus.sim.model_table: the [model] table of a run file builds the calibrated plant, and is validated."""

from __future__ import annotations

import numpy as np
import pytest

import echinus as ec
from echinus.eval.runs import RunConfig
from echinus.sim.model_table import ModelTable, gained_world

SPEC = ec.RobotSpec.paper12()


def test_model_table_is_the_nominal_plant_and_is_validated() -> None:
    gains = [1.02] * 6 + [0.98] * 6
    cfg = RunConfig.from_dict({"model": {"mu_s": 0.5, "k_n": 3e4, "leg_gains": gains}})
    p = cfg.make_plant("nominal")
    assert p.contact.mu_s == 0.5 and p.contact.k_n == 3e4
    np.testing.assert_allclose(p.leg_gains, gains)
    # A gain above 1 must not be cut by the speed clamp: the leg moves at 1.02 x the command.
    p.step(np.full(12, SPEC.leg_speed), 100)
    moved = p.state.leg_lengths - SPEC.leg_length_min
    np.testing.assert_allclose(moved[0], 1.02 * SPEC.leg_speed * 100 * p.dt, rtol=1e-9)
    assert cfg.make_plant("prototype").contact.mu_s != 0.5  # prototypes are still drawn around [contact]
    with pytest.raises(ec.ConfigError, match=r"model.leg_gains\[0\] = 2"):
        RunConfig.from_dict({"model": {"leg_gains": [2.0] + [1.0] * 11}}, "m.toml")
    with pytest.raises(ec.ConfigError, match="leg_gains"):
        RunConfig.from_dict({"model": {"leg_gains": [1.0] * 5}}, "m.toml")
    with pytest.raises(ec.ConfigError, match="mass_x"):
        ModelTable.from_dict({"mass_x": 1}, SPEC, "m.toml")


def test_gained_world_moves_each_leg_at_its_gain_and_never_slows_the_clamp() -> None:
    c = ec.ContactParams()
    plain = gained_world(SPEC, None, c, None, ec.DEFAULT_DT)
    assert type(plain) is ec.World and plain.robot == SPEC
    slow = gained_world(SPEC, None, c, np.full(12, 0.9), ec.DEFAULT_DT)
    assert slow.robot.leg_speed == SPEC.leg_speed  # the clamp is raised for fast legs only
    g = np.array([0.9] * 6 + [1.1] * 6)
    w = gained_world(SPEC, None, c, g, ec.DEFAULT_DT)
    assert w.robot.leg_speed == pytest.approx(1.1 * SPEC.leg_speed, rel=1e-12)
    w.step(np.full(12, SPEC.leg_speed), 100)  # 3 mm at most: inside the stroke
    moved = w.state.leg_lengths - SPEC.leg_length_min
    np.testing.assert_allclose(moved, g * SPEC.leg_speed * 100 * w.dt, rtol=1e-9)
