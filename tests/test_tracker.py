"""The circle-drawing tracker (Fig. 6): hand-computed geometry, the far rule, forward-only progress on
an O and a figure eight, the end, obstacles."""

import math

import numpy as np
import pytest

import echinus as ec
from echinus.control.routes import Route
from echinus.control.tracker import BoxObstacle, CircleObstacle, Tracker, circle_segment_intersection


def test_circle_segment_intersection_by_hand():
    # from (0, 0) to (2, 0), r = 1: (1, 0)
    np.testing.assert_allclose(circle_segment_intersection((0, 0), (2, 0), 1.0), [1, 0])
    # from (0, 0.6) to (2, 0.6), r = 1: x = sqrt(1 - 0.36) = 0.8
    np.testing.assert_allclose(circle_segment_intersection((0, 0.6), (2, 0.6), 1.0), [0.8, 0.6])
    # from (-0.5, -0.5) to (1, 1), r = 0.5: along the diagonal at 0.5 / sqrt 2
    h = 0.5 / math.sqrt(2)
    np.testing.assert_allclose(circle_segment_intersection((-0.5, -0.5), (1, 1), 0.5), [h, h], atol=1e-15)


def test_follow_rule_on_a_line():
    t = Tracker(Route.line(2.0), lookahead=0.2)
    c = t.update((0.5, 0.12))  # 0.12 < 0.2 from the line: target at x = 0.5 + sqrt(0.04 - 0.0144)
    assert c.mode == "follow"
    np.testing.assert_allclose(c.target, [0.5 + math.sqrt(0.04 - 0.0144), 0.0], atol=1e-12)
    assert c.heading == pytest.approx(math.atan2(-0.12, math.sqrt(0.04 - 0.0144)))
    assert c.progress == pytest.approx(0.5)


def test_far_rule_heads_perpendicular():
    t = Tracker(Route.line(2.0), lookahead=0.2)
    c = t.update((0.7, 0.5))
    assert c.mode == "approach" and c.cross_track == pytest.approx(0.5)
    assert c.heading == pytest.approx(-math.pi / 2)
    c = t.update((1.0, -0.3))
    assert c.heading == pytest.approx(math.pi / 2)


def test_lookahead_across_a_corner():
    # L path, robot at (1.9, 0), lookahead 0.2: the circle meets the second leg at (2, sqrt(0.03))
    t = Tracker(Route.l_shape(2.0, 2.0), lookahead=0.2)
    assert t.update((1.9, 0.0)).mode == "approach"  # progress 0: (1.9, 0) is beyond the 0.8 m window
    _drive(t, [(x, 0.0) for x in np.arange(0.0, 1.9, 0.1)])
    c = t.update((1.9, 0.0))
    np.testing.assert_allclose(c.target, [2.0, math.sqrt(0.04 - 0.01)], atol=1e-12)


def test_default_lookahead_is_robot_radius():
    assert Tracker(Route.line()).lookahead == pytest.approx(ec.RobotSpec.paper12().radius)


def _drive(tracker, points):
    return [tracker.update(p) for p in points]


def test_forward_only_on_o():
    o = Route.circle(0.8)
    t = Tracker(o, lookahead=0.2)
    # at the start the closest point is s = 0 (not the end, which coincides with it)
    assert t.update((0.0, 0.0)).progress == pytest.approx(0.0, abs=1e-9)
    # go round the circle; progress increases monotonically and finishes at the end, not at 0
    s = np.linspace(0.0, o.length, 200)
    cmds = _drive(t, o.point_at(s) * 0.999 + [0, 0.0008])
    prog = np.array([c.progress for c in cmds])
    assert np.all(np.diff(prog) >= 0)
    assert prog[-1] > o.length - 0.05
    assert cmds[-1].done and not any(c.done for c in cmds[:-5])
    # a point back at the start while progress is near the end must not reset progress
    assert t.update((0.1, 0.0)).progress >= prog[-1]


def test_forward_only_on_figure_eight():
    e = Route.figure_eight(0.6)
    t = Tracker(e, lookahead=0.2)
    s = np.linspace(0.0, e.length, 400)
    cmds = _drive(t, e.point_at(s))
    prog = np.array([c.progress for c in cmds])
    assert np.all(np.diff(prog) >= -1e-12)
    np.testing.assert_allclose(prog, s, atol=e.length / 399 + 1e-9)
    # at the middle crossing (origin, s = length / 2), the progress stays on the second loop
    mid = Tracker(e, lookahead=0.2)
    _drive(mid, e.point_at(np.linspace(0, e.length / 2, 200)))
    assert mid.update((0.0, 0.0)).progress == pytest.approx(e.length / 2, abs=0.02)


def test_done_at_end_of_line():
    t = Tracker(Route.line(1.0), lookahead=0.2, goal_tolerance=0.05)
    assert not t.update((0.5, 0.0)).done
    c = t.update((0.97, 0.0))
    assert c.done and c.mode == "done"


def test_obstacle_replans_the_path_along_the_shorter_arc():
    # Line along +x through an obstacle of radius 0.1 at (1, 0.05) inflated by 0.2 to R = 0.3: the
    # replanned path keeps R from the centre, and goes round the side the centre is not on (-y).
    t = Tracker(Route.line(2.0), lookahead=0.3, obstacles=[CircleObstacle((1.0, 0.05), 0.1)], clearance=0.2)
    pts = t.path.point_at(np.linspace(0, t.path.length, 2000))
    d = np.linalg.norm(pts - (1.0, 0.05), axis=1)
    assert d.min() == pytest.approx(0.3, abs=1e-3)
    near = pts[np.abs(pts[:, 0] - 1.0) < 0.05]
    assert np.all(near[:, 1] < -0.2)
    # Chord of the circle at y = 0 is 2 sqrt(0.3^2 - 0.05^2); the arc below replaces it.
    half = math.sqrt(0.3**2 - 0.05**2)
    arc = 0.3 * (2 * math.pi - 2 * math.acos(-0.05 / 0.3))
    assert t.path.length == pytest.approx(2.0 - 2 * half + arc, rel=0.01)
    # Heading from the start bends towards the detour side before reaching the circle.
    assert t.update((0.75, 0.0)).heading < -0.1


def test_obstacle_that_appears_keeps_progress_and_inside_rule():
    t = Tracker(Route.line(2.0), lookahead=0.2, clearance=0.2)
    t.update((0.4, 0.0))
    s0 = t.progress
    t.add_obstacle(BoxObstacle((1.0, 0.0), (0.1, 0.1)))
    assert t.progress == pytest.approx(s0, abs=0.02)
    # Inside the bare bounding radius (0.141) + half the clearance: head straight out (+y here).
    c = t.update((1.0, 0.15))
    assert c.mode == "avoid"
    assert c.heading == pytest.approx(math.pi / 2)
    far = Tracker(Route.line(2.0), lookahead=0.2, obstacles=[CircleObstacle((1.0, 1.0), 0.1)])
    assert far.update((0.2, 0.0)).mode == "follow"
    assert far.path is far.base_path  # an obstacle off the path changes nothing


def test_bad_tracker_inputs():
    with pytest.raises(ec.ConfigError, match="lookahead"):
        Tracker(Route.line(), lookahead=0.0)
    with pytest.raises(ec.ConfigError, match="obstacle.radius"):
        CircleObstacle((0, 0), -1.0)
    with pytest.raises(ec.ConfigError, match=r"obstacles\[0\]"):
        Tracker(Route.line(), obstacles=["rock"])


def test_reset_forgets_obstacles_that_appeared():
    t = Tracker(Route.line(2.0), lookahead=0.2)
    t.add_obstacle(CircleObstacle((1.0, 0.0), 0.1))
    assert t.path is not t.base_path
    t.reset()
    assert t.progress == 0.0 and not t.obstacles and t.path is t.base_path
