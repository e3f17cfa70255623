"""RobotSpec: presets, geometry, validation, TOML round trip."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import echinus as ec


def test_paper12_geometry() -> None:
    spec = ec.RobotSpec.paper12()
    d = spec.leg_directions
    assert spec.n_legs == 12
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    # Dodecahedron face normals: every leg has 5 neighbours at 63.43 deg and one opposite leg.
    cos = d @ d.T
    for row in cos:
        assert np.sum(np.isclose(row, 1 / math.sqrt(5), atol=1e-12)) == 5
        assert np.sum(np.isclose(row, -1.0, atol=1e-12)) == 1
    np.testing.assert_allclose(d.sum(axis=0), 0.0, atol=1e-12)
    # Table 2: 411.84 mm to 811.84 mm diameter.
    assert 2 * spec.leg_length_min == pytest.approx(0.41184)
    assert 2 * spec.leg_length_max == pytest.approx(0.81184)
    assert spec.leg_speed == pytest.approx(2 * 0.028)  # 2.8 cm/s doubled by the pulley
    assert spec.mass == pytest.approx(1.8196)
    assert spec.isotropic
    # Reset pose stands on three legs at 37.38 deg from the vertical.
    down = np.sort(-d[:, 2])[-3:]
    np.testing.assert_allclose(np.degrees(np.arccos(down)), 37.377, atol=0.01)


def test_nozaki32_and_fibonacci() -> None:
    s32 = ec.RobotSpec.nozaki32()
    assert s32.n_legs == 32
    ang = np.degrees(np.arccos(np.clip(s32.leg_directions @ s32.leg_directions.T, -1, 1)))
    # Truncated icosahedron: each pentagon centre (first 12) has 5 hexagon neighbours at 37.38 deg;
    # each hexagon centre has 3 pentagon neighbours at 37.38 deg and 3 hexagon ones at 41.81 deg.
    for i in range(32):
        near = np.sort(ang[i])[1:7]
        if i < 12:
            np.testing.assert_allclose(near[:5], 37.377, atol=0.01)
        else:
            np.testing.assert_allclose(near[:3], 37.377, atol=0.01)
            np.testing.assert_allclose(near[3:], 41.810, atol=0.01)
    for n in (6, 7, 20, 64):
        s = ec.RobotSpec.fibonacci(n)
        assert s.n_legs == n
        assert np.linalg.norm(s.leg_directions.sum(axis=0)) < 0.6  # nearly balanced
    with pytest.raises(ValueError, match=r"n = 5 is outside the allowed range \[6, 1024\]"):
        ec.RobotSpec.fibonacci(5)


def test_inertia_documented_value() -> None:
    # 12 uniform rods of 144.2 g from 0.03 m to 0.206 m plus a 89.2 g, 0.05 m hub sphere.
    j = ec.RobotSpec.paper12().inertia[0]
    r2 = (0.20592**3 - 0.03**3) / (3 * (0.20592 - 0.03))
    assert j == pytest.approx(12 * 0.1442 * r2 * 2 / 3 + 0.4 * (1.8196 - 12 * 0.1442) * 0.05**2)
    assert 0.015 < j < 0.025


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"leg_length_min": -0.1}, "leg_length_min = -0.1 is outside the allowed range"),
        ({"leg_length_max": 0.1}, "leg_length_max = 0.1 is outside the allowed range"),
        ({"foot_radius": 0.5}, "foot_radius"),
        ({"mass": 0.0}, "mass = 0.0 is outside"),
        ({"leg_speed": float("nan")}, "leg_speed.*finite"),
        ({"inertia": np.array([1.0, 0.1, 0.1])}, "inertia.*rigid body"),
        ({"leg_directions": np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 1.0]])}, r"leg_directions\[1\].*norm"),
    ],
)
def test_validation_names_key_value_and_range(change: dict[str, object], match: str) -> None:
    base = ec.RobotSpec.paper12().__dict__.copy()
    base.update(change)
    with pytest.raises(ValueError, match=match):
        ec.RobotSpec(**base)


def test_toml_round_trip_and_errors(tmp_path: Path) -> None:
    spec = ec.RobotSpec.nozaki32()
    f = tmp_path / "r.toml"
    spec.to_toml(f)
    back = ec.RobotSpec.from_toml(f)
    assert back == spec
    np.testing.assert_array_equal(back.leg_directions, spec.leg_directions)
    (tmp_path / "p.toml").write_text('[robot]\npreset = "paper12"\nmass = 2.5\n')
    p = ec.RobotSpec.from_toml(tmp_path / "p.toml")
    assert p.mass == 2.5 and p.n_legs == 12
    (tmp_path / "bad.toml").write_text('[robot]\npreset = "paper12"\nleg_speed = -1\n')
    with pytest.raises(ValueError, match=r"bad.toml: robot.leg_speed = -1 is outside the allowed range \(0, inf\] m/s"):
        ec.RobotSpec.from_toml(tmp_path / "bad.toml")
    (tmp_path / "unk.toml").write_text('[robot]\npreset = "paper12"\nlegspeed = 1\n')
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['legspeed'\]"):
        ec.RobotSpec.from_toml(tmp_path / "unk.toml")
    (tmp_path / "broken.toml").write_text("[robot\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        ec.RobotSpec.from_toml(tmp_path / "broken.toml")
    with pytest.raises(ValueError, match="preset = 'paper13' is unknown"):
        ec.RobotSpec.preset("paper13")
