"""The baseline gaits (docs/baselines.md): discrete face-to-face gait and inverse-kinematics rolling gait.
Plans are kinematic; deployments use the nominal plant like the proposed method's gaits."""

import math

import numpy as np
import pytest

import echinus as ec
from echinus import planners as bl
from echinus.control.controller import ClosedLoopController
from echinus.control.gaitfile import GaitFile
from echinus.control.loop import generate_gait, replay_gait
from echinus.control.routes import Route
from echinus.eval import baseline_compare as bc
from echinus.eval.scoring import score_run
from echinus.planners import common as pc
from echinus.planners import discrete as pd
from echinus.planners import ik as pik
from echinus.sim.plants import make_plant

SPEC = ec.RobotSpec.paper12()
LINE = Route.line(2.0)


@pytest.fixture(scope="module")
def discrete():
    return pd.discrete_plan(SPEC, LINE)


@pytest.fixture(scope="module")
def ik():
    return pik.ik_plan(SPEC, Route.line(1.0))


@pytest.fixture(scope="module")
def discrete_run(discrete):
    return replay_gait(make_plant("nominal", SPEC), discrete.gait)


def _check_consistent(g, tmp_path, method):
    v = SPEC.leg_speed
    assert g.meta["method"] == method
    assert np.all(np.abs(g.commands) <= v * (1 + 1e-12))
    assert np.all(g.leg_lengths >= SPEC.leg_length_min - 1e-12)
    assert np.all(g.leg_lengths <= SPEC.leg_length_max + 1e-12)
    # Leg lengths are the integrated commands (the end of each tick).
    l0 = np.asarray(g.initial["leg_lengths"])
    prev = np.vstack([l0, g.leg_lengths[:-1]])
    np.testing.assert_allclose(g.leg_lengths, np.clip(prev + g.commands * g.tick_period, SPEC.leg_length_min,
                                                      SPEC.leg_length_max), atol=1e-12)
    g.write(tmp_path / f"{method}.csv")
    back = GaitFile.read(tmp_path / f"{method}.csv", robot=SPEC)
    np.testing.assert_array_equal(back.commands, g.commands)
    np.testing.assert_array_equal(back.leg_lengths, g.leg_lengths)
    assert back.meta["method"] == method and back.meta["path"]["name"] == "line"
    assert back.tick_period == 0.01


def test_discrete_plan_is_consistent(discrete, tmp_path):
    assert discrete.reached
    _check_consistent(discrete.gait, tmp_path, "discrete")
    assert discrete.gait.meta["plan_summary"]["clipped_commands"] == 0


def test_ik_plan_is_consistent(ik, tmp_path):
    _check_consistent(ik.gait, tmp_path, "ik")
    # The base speed keeps every stance leg within the leg speed (no clipping while in stance).
    assert ik.gait.meta["plan_summary"]["clipped_stance_ticks"] == 0


def test_discrete_step_length_matches_geometry(discrete):
    # Retracted foot centres form an icosahedron of circumradius rho; the centre moves from above one
    # face's centroid to above the next: twice the face in-radius a/sqrt(3), plus the foot spheres
    # rolling through the exterior dihedral angle (pi - 138.19 deg).
    rho = SPEC.leg_length_min - SPEC.foot_radius
    a = rho / math.sin(2 * math.pi / 5)  # icosahedron edge from circumradius
    dihedral = math.acos(-math.sqrt(5) / 3)
    expected = a / math.sqrt(3) + SPEC.foot_radius * (math.pi - dihedral)
    assert expected == pytest.approx(0.1268, abs=2e-4)
    np.testing.assert_allclose(discrete.step_lengths, expected, rtol=1e-6)
    for st in discrete.steps:
        assert st.roll_angle == pytest.approx(math.pi - dihedral, abs=1e-6)
        assert SPEC.leg_length_min < SPEC.leg_length_min + st.extension <= SPEC.leg_length_max


def test_discrete_steps_go_in_three_directions(discrete):
    # Face-to-face steps are quantised to multiples of 60 deg from the start face's edge normals, and a
    # straight path needs the +-60 deg legs: a zigzag in the plan.
    ang = np.degrees([math.atan2(st.direction[1], st.direction[0]) for st in discrete.steps])
    np.testing.assert_allclose(np.round(ang / 60.0) * 60.0, ang, atol=1e-6)
    assert {60.0, -60.0} <= set(np.round(ang).tolist())
    off = pc.signed_offsets(LINE, discrete.rest_positions[:, :2])
    assert bc.side_changes(off) >= 2


def test_discrete_deployed_zigzags(discrete_run):
    off = pc.signed_offsets(LINE, discrete_run.position[::10, :2])
    assert bc.side_changes(off) >= 2
    assert bc.heading_alternations(LINE, discrete_run.position[:, :2]) >= 2
    end = discrete_run.position[-1, :2]
    assert end[0] > 1.5  # it moved along the line


@pytest.mark.xfail(strict=True, reason="In this simulator the proposed open-loop gait also crosses the line with "
                   "+-50-70 deg headings (docs/baselines.md); the paper's 'nearly linear' is not reproduced")
def test_proposed_does_not_zigzag():
    g, _ = generate_gait(make_plant("nominal", SPEC), ClosedLoopController(SPEC, LINE), timeout=200.0)
    run = replay_gait(make_plant("nominal", SPEC), g)
    assert bc.heading_alternations(LINE, run.position[:, :2]) < 2


def test_ik_stance_feet_on_the_ground_and_fixed_where_consistent():
    # Facing +x (start_yaw 0) legs pass within 10 deg of the vertical, where the drift law is checked;
    # rolling across edges (the default placement) they pass further from it.
    ik = pik.ik_plan(SPEC, Route.line(1.0), start_yaw=0.0)
    # Stance legs solve the ray-ground IK exactly: every stance foot touches the ground plane.
    z = ik.foot_heights()
    assert np.nanmax(np.abs(z)) < 1e-9
    # The rolling plan keeps a foot where it touched down only near the vertical; the drift off the
    # touchdown point follows the kinematic law x' = -v tan^2(theta). Within 10 deg of the vertical the
    # drift stays < 1 mm (the no-slip assumption holds in the model); over a whole stance it does not.
    w = np.einsum("kij,nj->kni", ik.rotation, SPEC.leg_directions)
    foot = ik.centre[:, None, :] + w * (ik.gait.leg_lengths - SPEC.foot_radius)[..., None]
    near = ik.stance & (-w[..., 2] > math.cos(math.radians(10)))
    checked = 0
    for i in range(SPEC.n_legs):
        k = np.flatnonzero(near[:, i])
        if k.size == 0:
            continue
        for seg in np.split(k, np.flatnonzero(np.diff(k) > 1) + 1):
            drift = np.linalg.norm(foot[seg, i, :2] - foot[seg[0], i, :2], axis=1)
            assert np.max(drift) < 1e-3
            checked += 1
    assert checked >= 2
    # Over a whole stance (touchdown at the stroke end, 55 deg ahead) the drift is centimetres.
    assert np.nanmax(ik.foot_errors()) > 0.01
    assert ik.gait.meta["plan_summary"]["touchdowns"] >= 3


def test_ik_fixed_point_variant():
    p = pik.ik_plan(SPEC, Route.line(0.3), ik_mode="fixed")
    assert p.gait.meta["method"] == "ik"
    assert np.all(np.abs(p.gait.commands) <= SPEC.leg_speed * (1 + 1e-12))


def test_deployments_move_along_the_line(discrete_run, ik):
    sc = score_run(discrete_run, LINE, SPEC)
    assert sc.completion > 0.8
    run = replay_gait(make_plant("nominal", SPEC), ik.gait)
    # The IK gait completes the 1 m line, drifting a little off it, and goes farther than planned:
    # the rear stance leg pushes the non-slipping front feet on (Nozaki et al.'s overshoot; the plan's
    # feet slide back at v tan^2(theta), the real ones do not). Measured: 1.33 m, 2 cm off the line.
    assert score_run(run, Route.line(1.0), SPEC).completion > 0.95
    assert np.max(run.position[:, 0]) > 1.15
    assert np.max(np.abs(run.position[:, 1])) < 0.1


def test_support_margin():
    tri = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    assert pc.support_margin(tri, [0.2, 0.3]) == pytest.approx(0.2)  # inside: distance to the nearest edge
    assert pc.support_margin(tri, [-0.1, 0.2]) == pytest.approx(-0.1)  # outside: minus the distance
    assert pc.support_margin(tri + [[0.2, 0.2]], [0.2, 0.3]) == pytest.approx(0.2)  # interior feet do not count
    assert pc.support_margin([[0.0, 0.0], [1.0, 0.0]], [0.5, 0.0]) == 0.0  # on a two-foot line: no margin
    assert pc.support_margin([[0.0, 0.0], [1.0, 0.0]], [0.5, 0.3]) == pytest.approx(-0.3)
    assert pc.support_margin(np.zeros((0, 2)), [0.0, 0.0]) == -math.inf


def test_ik_statics_decide_whether_it_rolls(ik):
    # The former defaults (0.24 m, the robot facing +x, 0.02 m/s): the rear leg's stroke ends while the
    # centre is still behind the front feet, so the plan leaves the centre outside its support polygon
    # for more than a fifth of the roll; deployed, the robot falls back onto its start face.
    old = pik.ik_plan(SPEC, Route.line(1.0), height=0.24, speed=0.02, start_yaw=0.0)
    assert old.gait.meta["plan_summary"]["unsupported_fraction"] > 0.2
    run = replay_gait(make_plant("nominal", SPEC), old.gait)
    assert score_run(run, Route.line(1.0), SPEC).completion < 0.15
    assert abs(run.position[-1, 0]) < 0.05  # rolled back to where it started
    # Rolling across a vertex (facing +x) leaves one stance foot at times, even at the default height.
    assert pik.ik_plan(SPEC, Route.line(0.6), start_yaw=0.0).gait.meta["plan_summary"]["min_support_margin_m"] < 0
    # The default plan (0.21 m, placed to roll across edges) keeps the centre over its feet throughout.
    assert ik.params["start_yaw_deg"] % 60 == 30
    assert ik.gait.meta["plan_summary"]["min_support_margin_m"] > 0
    assert np.all(ik.margin[ik.phase == 1] > 0)
    q = ik.gait.initial["orientation"]
    assert math.degrees(2 * math.atan2(q[3], q[0])) == pytest.approx(ik.params["start_yaw_deg"])


def test_baseline_gait_by_name():
    g = bl.baseline_gait("discrete", SPEC, Route.line(0.3))
    assert g.meta["method"] == "discrete"
    with pytest.raises(ec.ConfigError):
        bl.baseline_gait("nope", SPEC, Route.line(0.3))


def test_compiled_rate_limit_equals_the_python_reference():
    from echinus.planners.common import _rate_limited_commands, rate_limited_reference

    spec = ec.RobotSpec.paper12()
    rng = np.random.default_rng(4)
    # a plan that jumps (clipped at +-leg_speed) and leaves the stroke (clamped), from mid-stroke starts
    lengths = np.cumsum(rng.normal(0.0, 0.004, (3000, spec.n_legs)), axis=0) + 0.5 * (
        spec.leg_length_min + spec.leg_length_max)
    l0 = rng.uniform(spec.leg_length_min, spec.leg_length_max, spec.n_legs)
    c, o, k = _rate_limited_commands(spec, lengths, 0.01, l0)
    rc, ro, rk = rate_limited_reference(spec, lengths, 0.01, l0)
    np.testing.assert_array_equal(c, rc)
    np.testing.assert_array_equal(o, ro)
    assert k == rk and 0 < k < lengths.size
    assert np.all(np.abs(c) <= spec.leg_speed) and o.min() >= spec.leg_length_min and o.max() <= spec.leg_length_max
