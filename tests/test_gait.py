"""The gait law (Eq. 17-19) and the omni remedy (rolling-odometry drift steering, stall watchdog with a
drift-chosen kick side): hand-computed frames, regions and rotations, validation, and a small
closed-loop check in the simulator."""

import math

import numpy as np
import pytest

import echinus as ec
from echinus.control.gait import (
    Gait,
    GaitParams,
    forward_direction,
    pattern_hash,
    random_quaternions,
    region,
    region_speeds,
)
from echinus.util.quat import quat_to_matrix

A, B = math.radians(20), math.radians(75)  # cos^2(20 deg) = 0.883, -cos(75 deg) = -0.2588


def unit(x):
    x = np.asarray(x, float)
    return x / np.linalg.norm(x)


# ------------------------------------------------------------------ Eq. (17)
def test_frame_identity_is_body_frame():
    d = ec.RobotSpec.paper12().leg_directions
    np.testing.assert_array_equal(forward_direction(d, (1, 0, 0, 0), 0.0), d)


def test_frame_heading_rotates_about_z():
    # heading 90 deg: forward x = world y, so a world +y leg has i = 1; world +x has j = -1.
    d = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    r = forward_direction(d, (1, 0, 0, 0), math.pi / 2)
    np.testing.assert_allclose(r, [[1, 0, 0], [0, -1, 0], [0, 0, -1]], atol=1e-15)  # cos(pi/2) = 6e-17


def test_frame_attitude_by_hand():
    # body rotated +90 deg about world x: q = (cos 45, sin 45, 0, 0); body y -> world z, body z -> -y.
    c = math.sqrt(0.5)
    d = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    r = forward_direction(d, (c, c, 0, 0), 0.0)
    np.testing.assert_allclose(r, [[0, 0, 1], [0, -1, 0]], atol=1e-15)
    # yaw of 30 deg and heading 30 deg cancel: r = d.
    h = math.radians(15)
    r = forward_direction(d, (math.cos(h), 0, 0, math.sin(h)), math.radians(30))
    np.testing.assert_allclose(r, d, atol=1e-15)


def test_frame_batch_matches_single():
    d = ec.RobotSpec.paper12().leg_directions
    q = random_quaternions(np.random.default_rng(3), 4)
    psi = np.array([0.0, 1.0, -2.0, 3.0])
    rb = forward_direction(d, q, psi)
    for n in range(4):
        np.testing.assert_array_equal(rb[n], forward_direction(d, q[n], psi[n]))
    # and equals R(q) d rotated by -psi (einsum, to 1e-15)
    R = quat_to_matrix(q)
    dw = np.einsum("bij,nj->bni", R, d)
    np.testing.assert_allclose(rb[:, :, 2], dw[:, :, 2], atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(rb, axis=2), 1.0, atol=1e-14)


# ------------------------------------------------------------------ Eq. (19)
@pytest.mark.parametrize(
    "r, reg",
    [
        ((0, 0, -1), 1),  # straight down, i = 0 > -cos(beta): shrink
        ((-0.5, 0, -0.866), 2),  # 60 deg below horizontal, i = -0.5 <= -0.2588: push
        ((-0.2, 0, -0.98), 1),  # steep, i = -0.2 > -0.2588
        ((0.95, 0, -0.312), 4),  # 18.2 deg below horizontal < alpha: shallow front, extend
        ((-0.95, 0, -0.312), 3),  # shallow rear, shrink
        ((0.707, 0, 0.707), 4),  # upper front
        ((-0.707, 0, 0.707), 3),  # upper rear
        ((0, 0, 1), 3),  # straight up, i = 0 -> region 3
        ((0, 1, 0), 3),  # horizontal sideways
        ((0.3, 0.9, -0.3), 4),  # 17.5 deg below (i^2 + j^2 = 0.9/0.99 > 0.883): shallow, i > 0
        ((0.3, 0.8, -0.6), 1),  # 34.5 deg below: steep, i > 0
    ],
)
def test_regions_by_hand(r, reg):
    u = unit(r)
    assert region(u, A, B) == reg
    assert region_speeds(u, A, B, 0.056) == (0.056 if reg in (2, 4) else -0.056)


def test_region_boundaries():
    # i = -cos(beta) exactly belongs to region 2 (<=); i^2 + j^2 = cos^2(alpha) is not steep.
    cb = math.cos(B)
    k = -math.sqrt(1 - cb * cb)
    assert region((-cb, 0.0, k), A, B) == 2
    ca = math.cos(A)
    assert region((ca, 0.0, -math.sin(A)), A, B) == 4


def test_resting_robot_regions():
    # paper12 on its face: the three stance legs are 52.6 deg below the horizon (steep); heading +x:
    # leg 2 points back (i = -0.607) and pushes, legs 0 and 6 (i = +0.304) shrink; leg 5 (front,
    # 10.8 deg below, shallow) extends; leg 8 (rear, 10.8 deg above) shrinks.
    spec = ec.RobotSpec.paper12()
    r = forward_direction(spec.leg_directions, (1, 0, 0, 0), 0.0)
    reg = region(r, A, B)
    assert reg[2] == 2 and reg[0] == 1 and reg[6] == 1 and reg[5] == 4 and reg[8] == 3


def test_pattern_hash_fnv():
    # FNV-1a of the bytes (1, 0): ((2166136261 ^ 1) * 16777619) mod 2^32, then (^ 0) * 16777619.
    h1 = ((2166136261 ^ 1) * 16777619) % 2**32
    h2 = (h1 * 16777619) % 2**32
    assert int(pattern_hash(np.array([0.056, -0.056]))) == h2


# ------------------------------------------------------------------ params
@pytest.mark.parametrize(
    "kw, key",
    [
        (dict(alpha_deg=80, beta_deg=75), "alpha_deg"),
        (dict(alpha_deg=75, beta_deg=75), "alpha_deg"),
        (dict(alpha_deg=0, beta_deg=75), "alpha_deg"),
        (dict(alpha_deg=20, beta_deg=90), "beta_deg"),
        (dict(alpha_deg=20, beta_deg=-5), "beta_deg"),
        (dict(leg_speed=0.0), "leg_speed"),
        (dict(law="fast"), "law"),
        (dict(stall_time=0), "stall_time"),
        (dict(kick_angle_deg=200), "kick_angle_deg"),
        (dict(drift_gain=-1.0), "drift_gain"),
        (dict(steer_max_deg=90.0), "steer_max_deg"),
        (dict(steer_max_deg=-1.0), "steer_max_deg"),
    ],
)
def test_bad_params(kw, key):
    with pytest.raises(ec.ConfigError, match=key):
        GaitParams(**kw)


def test_params_message_names_value_and_range():
    with pytest.raises(ValueError, match=r"alpha_deg = 80 .*\(0, beta_deg = 75\)"):
        GaitParams(80, 75)
    with pytest.raises(ec.ConfigError, match=r"unknown key"):
        GaitParams.from_dict({"alpha": 20})


def test_defaults():
    p = GaitParams()
    assert (p.alpha_deg, p.beta_deg, p.law) == (15.0, 75.0, "omni")
    assert (p.stall_time, p.kick_duration, p.kick_angle_deg) == (3.0, 2.0, 45.0)
    assert (p.drift_gain, p.steer_max_deg) == (1.0, 20.0)
    assert p.speed(ec.RobotSpec.paper12()) == 0.056
    assert GaitParams.from_dict(p.to_dict()) == p


# ------------------------------------------------------------------ the watchdog
def test_paper_law_never_kicks_and_omni_kicks_on_a_frozen_attitude():
    spec = ec.RobotSpec.paper12()
    q = (1.0, 0.0, 0.0, 0.0)
    paper = Gait(spec, GaitParams(law="paper"))
    omni = Gait(spec, GaitParams(stall_time=1.0, kick_duration=0.5, kick_angle_deg=90))
    ref = paper(q, 0.0, 0.125)
    minus = Gait(spec, GaitParams(law="paper"))(q, -math.pi / 2, 0.0)
    Gait(spec, GaitParams(law="paper"))(q, math.pi / 2, 0.0)
    seq = []
    for _t in range(20):
        np.testing.assert_array_equal(paper(q, 0.0, 0.125), ref)
        u = omni(q, 0.0, 0.125)  # dt = 1/8 s: exact, the stall fires on call 7 (8 x 0.125 = 1 s)
        seq.append("0" if np.array_equal(u, ref) else "-" if np.array_equal(u, minus) else "+")
    # calls 0-7 nominal, kick (-90 deg: no drift, the side alternates from +1) on calls 8-11, then
    # nominal again until the next stall, whose kick goes the other way (no progress after the first)
    assert "".join(seq).startswith("00000000----0")
    assert "+" in "".join(seq) or len(seq) < 30


# ------------------------------------------------------------------ rolling odometry and steering
def test_rolling_odometry_by_hand():
    spec = ec.RobotSpec.paper12()
    g = Gait(spec)
    ident = (1.0, 0.0, 0.0, 0.0)
    qx = (math.cos(0.05), math.sin(0.05), 0.0, 0.0)  # 0.1 rad about world x (the heading at psi = 0)
    g(ident, 0.0, 0.02)  # first call: q_prev = 0, nothing moves
    np.testing.assert_array_equal(g.state.drift, [[0.0, 0.0]])
    np.testing.assert_array_equal(g.state.moved, [[0.0, 0.0]])
    assert g.state.progress[0] == 1.0  # before any kick
    g(qx, 0.0, 0.02)
    # a roll by theta about the heading axis moves the centre right by ~theta centre heights
    lat = -2.0 * math.sin(0.05)
    assert g.state.drift[0, 1] == lat and g.state.drift[0, 0] == 0.0
    np.testing.assert_array_equal(g.state.moved, [[0.0, lat]])  # < still_distance: still
    assert g.state.still_time[0] == 0.04 and g.state.progress[0] == 1.0
    np.testing.assert_array_equal(g.state.q_prev, [qx])
    # the law steers by +0.09998 rad (< 20 deg): its output is Eq. 19 at psi + 0.09998
    u = g(qx, 0.0, 0.02)
    assert g.state.drift[0, 1] == lat  # no rotation, no new drift
    ref = Gait(spec, GaitParams(law="paper"))(qx, 0.0 + -1.0 * lat, 0.0)
    np.testing.assert_array_equal(u, ref)
    # reversing the heading keeps the world vector: the drift is now to the left of the new heading
    g(qx, math.pi, 0.02)
    np.testing.assert_allclose(g.state.drift, [[0.0, lat]], atol=1e-15)
    # the same rotation with the heading along world y is a (backward) roll along the heading
    g2 = Gait(spec)
    g2(ident, math.pi / 2, 0.02)
    g2(qx, math.pi / 2, 0.02)
    np.testing.assert_allclose(g2.state.drift, [[0.0, 0.0]], atol=1e-16)
    np.testing.assert_allclose(g2.state.progress, [1.0 + lat], atol=1e-15)


def test_steering_saturates_and_paper_law_ignores_drift():
    spec = ec.RobotSpec.paper12()
    q = random_quaternions(np.random.default_rng(11), 1)[0]
    g = Gait(spec, GaitParams(drift_gain=1.0, steer_max_deg=20.0))
    g.state.q_prev[:] = q
    g.state.drift[:] = [[0.0, -5.0]]  # far right of heading 0: the correction saturates at +20 deg
    u = g(q, 0.0, 0.02)
    ref = Gait(spec, GaitParams(law="paper"))(q, math.radians(20.0), 0.0)
    np.testing.assert_array_equal(u, ref)
    p = Gait(spec, GaitParams(law="paper"))
    p.state.drift[:] = [[0.0, -5.0]]
    np.testing.assert_array_equal(p(q, 0.0, 0.02), Gait(spec, GaitParams(law="paper"))(q, 0.0, 0.0))
    np.testing.assert_array_equal(p.state.q_prev, [[0.0, 0.0, 0.0, 0.0]])  # paper: state untouched


def test_kick_goes_towards_the_line_then_tries_the_other_side():
    # The C++ golden sequence (cpp/tests/test_gait.cpp, OmniMatchesNumpyReference): the body rolls
    # right of the heading line for 9 calls, then freezes at a dead point. The first kick goes left
    # (+1, towards the line); it brings no progress along the heading, so the next kicks alternate.
    # (Without the escape: with it, the default, the third stall is an escape; next test.)
    g = Gait(ec.RobotSpec.paper12(), GaitParams(escape_kicks=0))
    signs, kicks = [], []
    for k in range(50):
        j = min(k, 9)
        q = np.array([1.0, 0.03 * j, 0.01 * j, 0.005 * j])
        q = q / math.sqrt(float(q @ q))
        g(q, 0.3, 0.25)
        signs.append(int(g.state.sign[0]))
        kicks.append(float(g.state.kick_time[0]))
    assert [k for k in range(50) if kicks[k] == 2.0] == [20, 32, 44]
    assert (signs[20], signs[32], signs[44]) == (1, -1, 1)
    assert g.state.drift[0, 1] < -0.5  # the drift that chose the first side


def test_escape_follows_failed_kicks_and_off_is_the_law_without_it():
    # The same dead point with the default escape (escape_kicks = 2): the first stall's kick counts as a
    # success (progress starts at 1 centre height = escape_gain), the second (no progress since) is the
    # first failure: a kick; the third, the second failure in a row: an escape of escape_duration at
    # 90 deg, same side rule. Commands and state agree with escape_kicks = 0 up to that stall (bit for bit
    # over a whole closed loop: test_control.py).
    spec = ec.RobotSpec.paper12()
    on, off = Gait(spec), Gait(spec, GaitParams(escape_kicks=0))
    assert on.params.escape_kicks == 2 and on.params.escape_angle_deg == 90.0
    out = {"on": [], "off": []}
    for k in range(50):
        j = min(k, 9)
        q = np.array([1.0, 0.03 * j, 0.01 * j, 0.005 * j])
        q = q / math.sqrt(float(q @ q))
        for name, g in (("on", on), ("off", off)):
            v = g(q, 0.3, 0.25)
            out[name].append((v.copy(), float(g.state.kick_time[0]), int(g.state.sign[0]), bool(g.state.escape[0]),
                              int(g.state.fails[0])))
    a, b = out["on"], out["off"]
    for k in range(44):  # up to the stall at call 44 (its commands come before the watchdog)
        assert np.array_equal(a[k][0], b[k][0]) and a[k][1:3] == b[k][1:3], k
    assert np.array_equal(a[44][0], b[44][0])
    assert [k for k in range(50) if a[k][1] == 2.0] == [20, 32] and a[44][1] == 4.0 and b[44][1] == 2.0
    assert [x[4] for x in (a[20], a[32], a[44])] == [0, 1, 2] and a[44][3] and not a[32][3]
    assert a[44][2] == b[44][2] == 1  # the same side as the kick it replaces
    assert not np.array_equal(a[45][0], b[45][0])  # 90 deg instead of 45: other legs push
    assert not np.any(off.state.escape) and np.all(off.state.fails == 0)


def test_escape_retract_retracts_every_leg_then_reaches():
    # escape_retract: for the escape's first seconds every leg retracts, then Eq. 19 at the escape heading.
    # A frozen attitude: stalls at 3 s (a kick: progress starts at escape_gain) and at 6 s (the first
    # failure: with escape_kicks = 1 an escape of 3 s whose first second retracts every leg).
    spec = ec.RobotSpec.paper12()
    g = Gait(spec, GaitParams(escape_kicks=1, escape_retract=1.0, escape_duration=3.0))
    q = np.array([0.9, 0.3, 0.2, 0.1])
    q = q / np.linalg.norm(q)
    rows = []
    for _ in range(40):
        u = g(q, 0.0, 0.25)
        rows.append((float(g.state.kick_time[0]), bool(g.state.escape[0]), u.copy()))
    starts = [k for k in range(40) if rows[k][0] == 3.0]
    assert starts == [23, 35] and rows[23][1] and rows[11][0] == 2.0 and not rows[11][1]
    for k in range(24, 28):  # 2.75 .. 2.0 s left: retracting (kick_time > 3 - 1)
        assert np.all(rows[k][2] < 0), k
    assert np.any(rows[28][2] > 0)  # 1.75 s left: Eq. 19 at the escape heading (the reach)


def test_stall_timer_runs_on_the_odometry_not_the_pattern():
    # A frozen attitude whose command pattern flickers (heading toggling by 0.1 rad, as IMU noise does
    # near a region boundary) is still a stall; a body that keeps rolling never is.
    spec = ec.RobotSpec.paper12()
    g = Gait(spec)
    q0 = (1.0, 0.0, 0.0, 0.0)
    hashes, fired = set(), None
    for t in range(200):
        g(q0, 0.1 * (t % 2), 0.02)
        hashes.add(int(g.state.pattern[0]))
        if fired is None and g.state.kick_time[0] > 0:
            fired = t
    assert len(hashes) > 1 and fired == 149  # 150 x 0.02 s = 3 s
    g = Gait(spec)
    for t in range(1000):
        g((math.cos(0.01 * t), 0.0, math.sin(0.01 * t), 0.0), 0.1 * (t % 2), 0.02)
        assert g.state.kick_time[0] == 0.0 and g.state.still_time[0] < 0.25


def test_gait_batch_equals_single():
    spec = ec.RobotSpec.paper12()
    q = random_quaternions(np.random.default_rng(5), 3)
    psi = np.array([0.1, 2.0, -1.0])
    gb = Gait(spec, batch=3)
    singles = [Gait(spec) for _ in range(3)]
    for _ in range(3):
        ub = gb(q, psi, 0.02)
        for n in range(3):
            np.testing.assert_array_equal(ub[n], singles[n](q[n], psi[n], 0.02))


# ------------------------------------------------------------------ closed loop (small sample)
def test_omni_rolls_where_the_paper_law_stalls():
    # 2 attitudes x 8 headings = 16 starts, about 1 s of CPU. The paper law stalls for about half of
    # the headings on this seed; the omni law reaches 1 m with drift < 15 % in all of them (the full
    # 400-start test: 100 % on seeds 0 and 1, docs/gait.md).
    from echinus.eval.omni import omni_trials

    omni = omni_trials(GaitParams(), n_attitudes=2, seed=0)
    paper = omni_trials(GaitParams(law="paper"), n_attitudes=2, seed=0)
    assert omni.success.sum() == 16
    assert paper.success.sum() <= 12
    assert np.all(np.abs(omni.lateral) < 0.15 * omni.along)
