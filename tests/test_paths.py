"""Paths: arc lengths against analytic values, parameterisation, closest point, files, bad input."""

import math

import numpy as np
import pytest

import echinus as ec
from echinus.control.routes import ARC_POINTS, Route

# A circle sampled with n points per turn is an inscribed polygon: relative length error
# 1 - sin(pi/n)/(pi/n) ~ pi^2 / (6 n^2) = 3.2e-6 for n = 720; tolerances below use 1e-5.
POLY = 1e-5


def test_preset_lengths():
    assert Route.preset("line").length == pytest.approx(2.0, abs=1e-12)
    assert Route.preset("l").length == pytest.approx(4.0, abs=1e-12)
    assert Route.preset("o").length == pytest.approx(2 * math.pi * 0.8, rel=POLY)
    assert Route.preset("s").length == pytest.approx(2 * math.pi * 0.8, rel=POLY)
    assert Route.preset("eight").length == pytest.approx(4 * math.pi * 0.6, rel=POLY)
    n = ARC_POINTS
    assert Route.circle(1.0).length == pytest.approx(2 * n * math.sin(math.pi / n), rel=1e-12)


def test_unknown_preset_lists_allowed():
    with pytest.raises(ec.ConfigError, match=r"path = 'zigzag' is unknown; allowed: line, s, o, l, eight"):
        Route.preset("zigzag")


def test_point_and_tangent_on_l():
    p = Route.l_shape(2.0, 2.0)
    np.testing.assert_allclose(p.point_at(1.0), [1.0, 0.0])
    np.testing.assert_allclose(p.point_at(3.0), [2.0, 1.0])
    np.testing.assert_allclose(p.point_at(10.0), [2.0, 2.0])  # clamped
    np.testing.assert_allclose(p.tangent_at(0.5), [1.0, 0.0])
    np.testing.assert_allclose(p.tangent_at(2.5), [0.0, 1.0])
    np.testing.assert_allclose(p.point_at([0.0, 2.0, 4.0]), [[0, 0], [2, 0], [2, 2]])


def test_circle_points_lie_on_circle():
    o = Route.circle(0.8)
    s = np.linspace(0, o.length, 37)
    pts = o.point_at(s)
    r = np.linalg.norm(pts - [0.0, 0.8], axis=1)
    # between vertices a chord is inside the circle by at most R (1 - cos(pi/n)) = 7.6e-6 m
    assert np.all(r <= 0.8 + 1e-12) and np.all(r >= 0.8 - 0.8 * (1 - math.cos(math.pi / ARC_POINTS)) - 1e-12)
    # a quarter of the way round (CCW from the origin) is (0.8, 0.8)
    np.testing.assert_allclose(o.point_at(o.length / 4), [0.8, 0.8], atol=1e-5)
    np.testing.assert_allclose(o.tangent_at(0.0), [1.0, 0.0], atol=0.005)  # first chord, 0.25 deg


def test_closest_and_window():
    p = Route.line(2.0)
    s, foot, d = p.closest([0.5, 0.3])
    assert (s, d) == pytest.approx((0.5, 0.3))
    np.testing.assert_allclose(foot, [0.5, 0.0])
    s, _, d = p.closest([0.5, 0.3], s_min=1.0, s_max=1.5)
    assert s == pytest.approx(1.0) and d == pytest.approx(math.hypot(0.5, 0.3))
    # on the O, the start and the end coincide: the search window decides
    o = Route.circle(0.8)
    assert o.closest([0.0, -0.1])[0] == pytest.approx(0.0, abs=1e-9)
    assert o.closest([0.0, -0.1], s_min=o.length - 0.3)[0] == pytest.approx(o.length, abs=1e-9)


def test_cross_track():
    p = Route.l_shape(2.0, 2.0)
    d = p.cross_track([[1.0, 0.2], [2.5, 1.0], [3.0, 3.0], [1.0, 1.0]])
    np.testing.assert_allclose(d, [0.2, 0.5, math.hypot(1, 1), 1.0])


def test_s_and_eight_shapes():
    s = Route.preset("s")
    np.testing.assert_allclose(s.end, [0.0, 3.2], atol=1e-12)
    np.testing.assert_allclose(s.point_at(s.length / 4), [0.8, 0.8], atol=1e-5)
    np.testing.assert_allclose(s.point_at(3 * s.length / 4), [-0.8, 2.4], atol=1e-5)
    e = Route.preset("eight")
    np.testing.assert_allclose(e.point_at(e.length / 2), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(e.point_at(5 * e.length / 8), [0.6, -0.6], atol=1e-5)  # lower loop, clockwise
    np.testing.assert_allclose(e.point_at(3 * e.length / 4), [0.0, -1.2], atol=1e-5)


def test_files(tmp_path):
    t = tmp_path / "p.toml"
    t.write_text('[path]\nname = "zig"\npoints = [[0, 0], [1, 0], [1, 1]]\n')
    p = Route.from_toml(t)
    assert p.name == "zig" and p.length == pytest.approx(2.0)
    t.write_text('[path]\npreset = "o"\n')
    assert Route.from_toml(t).length == pytest.approx(2 * math.pi * 0.8, rel=POLY)
    c = tmp_path / "w.csv"
    c.write_text("x [m],y [m]\n0,0\n3,4\n")
    assert Route.from_csv(c).length == pytest.approx(5.0)


def test_bad_files(tmp_path):
    t = tmp_path / "p.toml"
    t.write_text('[path]\npoints = [[0, 0]]\n')
    with pytest.raises(ec.ConfigError, match="at least 2"):
        Route.from_toml(t)
    t.write_text('[path]\npoints = [[0, 0], [1, 0]]\ncolour = "red"\n')
    with pytest.raises(ec.ConfigError, match="colour"):
        Route.from_toml(t)
    c = tmp_path / "w.csv"
    c.write_text("x,y\n0,0\n1,oops\n")
    with pytest.raises(ec.ConfigError, match="line 3"):
        Route.from_csv(c)
    with pytest.raises(ec.ConfigError, match="radius"):
        Route.circle(-1.0)


def test_cross_track_equals_brute_force_on_curved_paths():
    rng = np.random.default_rng(1)
    for p in (Route.preset("s"), Route.s_curve(0.5), Route.preset("eight"), Route.preset("l")):
        q = rng.uniform(-1.5, 1.5, (3000, 2)) + p.points.mean(axis=0)
        a = p.points[:-1]
        d = np.diff(p.points, axis=0)
        L = np.linalg.norm(d, axis=1)
        t = np.clip(np.einsum("kmd,md->km", q[:, None, :] - a[None], d / L[:, None]), 0.0, L[None])
        foot = a[None] + (d / L[:, None])[None] * t[..., None]
        brute = np.min(np.linalg.norm(foot - q[:, None, :], axis=2), axis=1)
        np.testing.assert_allclose(p.cross_track(q), brute, atol=1e-12)


def _walk_near(p: Route, rng: np.random.Generator, n: int) -> np.ndarray:
    """A wandering trajectory along and around ``p`` (consecutive points close, as a run's are)."""
    s = np.cumsum(rng.uniform(0.0, 2.0 * p.length / n, n))
    off = np.cumsum(rng.normal(0.0, 0.01, (n, 2)), axis=0)
    return p.point_at(np.minimum(s, p.length)) + off


def test_compiled_cross_track_is_the_minimum_over_all_segments_bit_for_bit():
    # The same operations as route.hpp's segment_d2 over every segment, in NumPy: the compiled
    # version prunes chunks of segments by their bounding circles, which must never change the minimum.
    rng = np.random.default_rng(2)
    for p in (Route.preset("s"), Route.preset("o"), Route.preset("eight"), Route.preset("line"),
              Route.polyline([[0, 0], [1, 0], [1, 1e-3], [2, 0], [2, 2], [0, 2]])):
        q = np.vstack([_walk_near(p, rng, 4000), rng.uniform(-3.0, 3.0, (500, 2))])
        d, L = p._dir, p._seg_len
        r = q[:, None, :] - p.points[None, :-1]
        t = np.minimum(np.maximum(r[..., 0] * d[:, 0] + r[..., 1] * d[:, 1], 0.0), L)
        e0, e1 = r[..., 0] - d[:, 0] * t, r[..., 1] - d[:, 1] * t
        np.testing.assert_array_equal(p.cross_track(q), np.sqrt(np.min(e0 * e0 + e1 * e1, axis=1)))
    assert p.cross_track(np.zeros((0, 2))).shape == (0,)


def test_compiled_progress_equals_the_python_reference():
    from echinus.eval.scoring import path_progress

    rng = np.random.default_rng(3)
    for p in (Route.preset("s"), Route.preset("o"), Route.preset("eight"), Route.preset("l")):
        q = _walk_near(p, rng, 1500)
        ref = path_progress(p, q, 0.5)
        np.testing.assert_array_equal(p.progress(q, 0.5), ref)
        assert np.all(np.diff(ref) >= 0.0) and ref[-1] > 0.5 * p.length  # forward-only, and it got somewhere
