"""Terrain geometry (through the C++ core), generators and files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import echinus as ec


def test_flat_and_slope_distances() -> None:
    d, n = ec.Terrain.flat(0.1).signed_distance([[0, 0, 0.5], [3, -2, 0.0]])
    np.testing.assert_allclose(d, [0.4, -0.1])
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, 1]])
    a = math.radians(20)
    d, n = ec.Terrain.slope(20).signed_distance([[0, 0, 1.0]])
    assert d[0] == pytest.approx(math.cos(a))
    np.testing.assert_allclose(n[0], [math.sin(a), 0, math.cos(a)])


def test_box_on_ground() -> None:
    box = ec.Terrain().with_box((1.0, 0.0, 0.05), (0.2, 0.1, 0.05), yaw=math.pi / 2)
    d, n = box.signed_distance([[1.0, 0.0, 0.3], [1.0, 0.25, 0.05], [1.2, 0.0, 0.05]])
    np.testing.assert_allclose(d, [0.2, 0.05, 0.1], atol=1e-12)  # after yaw the long side runs along y
    np.testing.assert_allclose(n[1], [0, 1, 0], atol=1e-12)
    # With the floor, the nearest surface wins.
    d, _ = box.with_box((5, 5, -1), (1, 1, 1)).signed_distance([[1.2, 0.0, 0.05]])
    assert d[0] == pytest.approx(0.1)
    d, _ = ec.Terrain.flat().with_box((1.0, 0.0, 0.05), (0.2, 0.1, 0.05)).signed_distance([[1.3, 0.0, 0.05]])
    assert d[0] == pytest.approx(0.05)


def test_heightfield_bump() -> None:
    h = np.zeros((11, 11))
    h[5, 5] = 0.1
    t = ec.Terrain.heightfield(h, 0.1, origin=(-0.5, -0.5))
    d, n = t.signed_distance([[0.05, 0.05, 0.3], [2.0, 0.0, 0.3]])
    # Cell centre next to the peak: bilinear height 0.025, gradient (-0.5, -0.5).
    assert d[0] == pytest.approx((0.3 - 0.025) / math.sqrt(1.5))
    np.testing.assert_allclose(n[0], np.array([0.5, 0.5, 1.0]) / math.sqrt(1.5))
    assert math.isinf(d[1])  # off the grid: no surface


def test_boards_reproducible_and_bounded() -> None:
    a, b, c = ec.Terrain.boards(seed=4), ec.Terrain.boards(seed=4), ec.Terrain.boards(seed=5)
    assert a.to_dict() == b.to_dict()
    assert a.to_dict() != c.to_dict()
    boxes = [p for p in a.primitives if p.kind == "box"]
    tops = np.array([p.center[2] + p.half_extents[2] for p in boxes])
    assert np.all(np.isclose([2 * p.half_extents[2] for p in boxes], 0.02))  # 2 cm boards
    assert tops.max() <= 0.2 + 1e-12 and tops.min() > 0
    piles = np.isclose(tops, 0.02).sum()  # one bottom board per pile
    assert piles == 24
    # The start stays clear: no board within 0.5 m of the origin.
    d, _ = ec.Terrain(list(boxes)).signed_distance([[0.0, 0.0, 0.01]])
    assert d[0] > 0.5


def test_robot_rests_on_a_box(tmp_path: Path) -> None:
    spec = ec.RobotSpec.paper12()
    t = ec.Terrain.flat().with_box((0.0, 0.0, 0.05), (0.5, 0.5, 0.05))
    w = ec.World(spec, t)
    w.reset(position=(0, 0, spec.rest_height() + 0.1 + 0.01))
    w.step(np.zeros(12), round(2.0 / w.dt))
    assert w.state.position[2] == pytest.approx(spec.rest_height() + 0.1, abs=1e-3)


def test_toml_round_trip_and_errors(tmp_path: Path) -> None:
    h = np.arange(12.0).reshape(3, 4) * 0.01
    t = ec.Terrain.flat().with_box((1, 2, 0.1), (0.3, 0.2, 0.1), yaw=0.4).with_heightfield(h, 0.2, (5, 5))
    f = tmp_path / "t.toml"
    t.to_toml(f)
    back = ec.Terrain.from_toml(f)
    assert back.to_dict() == t.to_dict()
    (tmp_path / "b.toml").write_text("[terrain]\npreset = 'boards'\nseed = 3\n")
    assert ec.Terrain.from_toml(tmp_path / "b.toml").to_dict() == ec.Terrain.boards(3).to_dict()
    (tmp_path / "bad.toml").write_text("[[terrain.box]]\ncenter = [0, 0, 0]\nhalf_extents = [0.1, -0.1, 0.1]\n")
    with pytest.raises(ValueError, match=r"bad.toml.*half_extents\[1\] = -0.1 is outside the allowed range"):
        ec.Terrain.from_toml(tmp_path / "bad.toml")
    (tmp_path / "miss.toml").write_text("[[terrain.box]]\ncenter = [0, 0, 0]\n")
    with pytest.raises(ValueError, match="missing key 'half_extents'"):
        ec.Terrain.from_toml(tmp_path / "miss.toml")
    with pytest.raises(ValueError, match="normal"):
        ec.Terrain.plane((0, 0, 0))


def test_core_copy_is_built_once_and_not_pickled():
    # World, Loop and the queries copy the core terrain, so one build serves them all (it cost 0.12 s
    # on 10,000 primitives at every World.reset's start check); a pickled terrain rebuilds its own.
    import pickle

    t = ec.Terrain.boards(seed=3, max_height=0.2, count=4)
    assert t._to_core() is t._to_core()
    w = ec.World(ec.RobotSpec.paper12(), t)
    w.reset()
    u = pickle.loads(pickle.dumps(t))
    assert u._core is None and len(u) == len(t)
    q = [[0.3, 0.1, 0.05], [1.0, -0.2, 0.5]]
    np.testing.assert_array_equal(u.signed_distance(q)[0], t.signed_distance(q)[0])
