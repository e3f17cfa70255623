"""echinus.sim.mjcf and echinus.sim.mujoco_world: the MJCF export and the MuJoCo plant against echinus'
conventions and physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip(
    "mujoco", reason="MuJoCo is an optional extra; enable these tests with: pip install 'echinus[mujoco]'"
)

import echinus as ec  # noqa: E402
from echinus.sim import mujoco_world as em  # noqa: E402

SPEC = ec.RobotSpec.paper12()
G = 9.81


def _settle(w: object, seconds: float = 1.5) -> None:
    n = int(round(seconds / w.dt))  # type: ignore[attr-defined]
    w.step(np.zeros(SPEC.n_legs), n)  # type: ignore[attr-defined]


def _static_overlap(contact: ec.ContactParams) -> float:
    """Resting on three symmetric feet, each carries m g / 3 along the vertical normal: F / k_n."""
    return SPEC.mass * G / 3.0 / contact.k_n


def test_mjcf_file_loads_with_every_primitive(tmp_path):
    hf = np.zeros((6, 5))
    hf[2:4, 1:4] = 0.03
    terrain = (ec.Terrain.flat().with_box((1.0, 0.0, 0.05), (0.2, 0.1, 0.05), yaw=0.3)
               .with_heightfield(hf, 0.1, (-2.0, -1.0)))
    path = tmp_path / "robot.xml"
    em.write_mjcf(path, SPEC, terrain, ec.ContactParams(), dt=1e-3)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert (m.nu, m.njnt, m.nq, m.nv, m.nhfield) == (12, 13, 19, 18, 1)
    assert m.opt.timestep == 1e-3
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # the whole robot weighs spec.mass; the base carries spec.inertia
    assert sum(m.body_mass) == pytest.approx(SPEC.mass, rel=1e-12)
    np.testing.assert_allclose(m.body_inertia[m.body("base").id], SPEC.inertia, rtol=1e-12)
    # actuators: speed command and force limits from the spec
    np.testing.assert_allclose(m.actuator_ctrlrange[0], [-SPEC.leg_speed, SPEC.leg_speed])
    np.testing.assert_allclose(m.actuator_forcerange[0], [-SPEC.force_limit, SPEC.force_limit])
    np.testing.assert_allclose(m.jnt_range[m.joint("leg3").id], [0.0, SPEC.stroke])
    # only feet collide, and only with the terrain
    foot = m.geom("foot0")
    assert foot.contype[0] == 1 and foot.conaffinity[0] == 0 and foot.friction[0] == 0.6
    for g in ("hub", "rod0"):
        assert m.geom(g).contype[0] == 0 and m.geom(g).conaffinity[0] == 0
    # the solref mapping realises k_n and c_n exactly (module doc)
    c = ec.ContactParams()
    mp = em.contact_mapping(m)
    assert mp["k_n"] == pytest.approx(c.k_n, rel=1e-9) and mp["c_n"] == pytest.approx(c.c_n, rel=1e-9)


def test_foot_tip_is_at_leg_length():
    m = em.build_model(SPEC)
    d = mujoco.MjData(m)
    legs = np.linspace(SPEC.leg_length_min, SPEC.leg_length_max, SPEC.n_legs)
    em.set_state(m, d, SPEC, (0.3, -0.2, 1.0), (math.cos(0.2), math.sin(0.2), 0.0, 0.0), legs)
    R = d.xmat[m.body("base").id].reshape(3, 3)
    for i in range(SPEC.n_legs):
        centre = d.geom_xpos[m.geom(f"foot{i}").id]
        tip = centre + SPEC.foot_radius * (R @ SPEC.leg_directions[i])
        assert np.linalg.norm(tip - d.qpos[:3]) == pytest.approx(legs[i], abs=1e-12)


def test_state_round_trips_exactly():
    w = em.MujocoWorld(SPEC)
    rng = np.random.default_rng(3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    pos, vel, om = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    legs = rng.uniform(SPEC.leg_length_min, SPEC.leg_length_max, SPEC.n_legs)
    w.reset(pos, q, legs, vel, om)
    s = w.state
    assert s.time == 0.0
    assert np.array_equal(s.position, pos) and np.array_equal(s.velocity, vel)
    assert np.array_equal(s.angular_velocity, om)
    assert np.array_equal(s.orientation, q / np.linalg.norm(q))
    np.testing.assert_allclose(s.leg_lengths, legs, rtol=0, atol=1e-15)  # stored as legs - leg_length_min
    assert np.array_equal(s.leg_rates, np.zeros(SPEC.n_legs))


def test_free_joint_angular_velocity_is_in_the_body_frame():
    """MuJoCo integrates the free joint's quaternion as q <- q * exp(w h / 2): w is in the body frame,
    the convention of Eq. (1) and of echinus.World."""
    m = em.build_model(SPEC)
    q = np.array([math.cos(0.6), math.sin(0.6), 0.0, 0.0])  # 69 deg about x
    w_body = np.array([0.0, 0.0, 1.0])
    h = 1e-3
    qpos = np.zeros(m.nq)
    qpos[3:7] = q
    qvel = np.zeros(m.nv)
    qvel[3:6] = w_body
    mujoco.mj_integratePos(m, qpos, qvel, h)
    dq = np.zeros(4)
    mujoco.mju_axisAngle2Quat(dq, w_body, h)
    body, world = np.zeros(4), np.zeros(4)
    mujoco.mju_mulQuat(body, q, dq)
    mujoco.mju_mulQuat(world, dq, q)
    np.testing.assert_allclose(qpos[3:7], body, atol=1e-14)
    assert np.abs(qpos[3:7] - world).max() > 1e-4


def test_resting_height_matches_echinus_and_geometry():
    """Both engines are soft: the rest height is the geometric one less the static overlap
    m g / (3 k_n) = 0.30 mm. The solref mapping makes MuJoCo's static stiffness exactly k_n, so the
    two agree to within what MuJoCo adds: the stroke-end limit's compliance (< 0.1 um here) and
    what is left of the settling after 1.5 s. Tolerance 2 um = 0.7 % of the overlap."""
    contact = ec.ContactParams()
    z_expect = SPEC.rest_height() - _static_overlap(contact)
    mj, core = em.MujocoWorld(SPEC, contact=contact), ec.World(SPEC, contact=contact)
    _settle(mj)
    _settle(core)
    sm, se = mj.state, core.state
    assert sm.position[2] == pytest.approx(z_expect, abs=2e-6)
    assert sm.position[2] == pytest.approx(se.position[2], abs=2e-6)
    np.testing.assert_allclose(sm.position[:2], 0.0, atol=1e-6)
    # the same three stance feet carry the weight, and the loads agree with echinus
    np.testing.assert_allclose(sm.contact_forces.sum(axis=0), [0.0, 0.0, SPEC.mass * G], atol=1e-6)
    np.testing.assert_allclose(sm.leg_loads, se.leg_loads, atol=1e-3)
    assert np.count_nonzero(sm.leg_loads > 1.0) == 3


def test_leg_extends_at_speed_and_stops_at_the_stroke_end():
    w = em.MujocoWorld(SPEC, gravity=(0.0, 0.0, 0.0))
    w.reset(position=(0.0, 0.0, 1.0))
    u = np.zeros(SPEC.n_legs)
    u[4] = SPEC.leg_speed
    steps = int(round(1.0 / w.dt))  # per second
    w.step(u, steps // 10)  # 0.1 s: past the servo's start-up (a v / F = kv dt v / F, a few ms)
    s0 = w.state
    w.step(u, steps)
    s1 = w.state
    assert (s1.leg_lengths[4] - s0.leg_lengths[4]) / 1.0 == pytest.approx(SPEC.leg_speed, rel=1e-3)
    assert s1.leg_rates[4] == pytest.approx(SPEC.leg_speed, rel=1e-3)
    np.testing.assert_allclose(np.delete(s1.leg_lengths, 4), SPEC.leg_length_min, atol=1e-9)
    w.step(u * 10.0, 3 * steps)  # over-commanded: clamped to leg_speed; 4.1 s in all > stroke / v = 3.6 s
    s2 = w.state
    assert s2.leg_lengths[4] == pytest.approx(SPEC.leg_length_max, abs=1e-5)
    assert abs(s2.leg_rates[4]) < 1e-4


def test_box_and_heightfield_are_where_echinus_puts_them():
    """Rays from above hit MuJoCo's box and heightfield where echinus' signed distance says the
    surface is (the rotated box's corner region and a planar, x/y-asymmetric heightfield, where
    MuJoCo's triangles and echinus' bilinear patches coincide)."""
    nx, ny, cell, origin = 11, 7, 0.1, (2.0, -0.3)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    heights = 0.05 + 0.02 * i + 0.05 * j  # heights[i, j] at (origin_x + i cell, origin_y + j cell)
    terrain = (ec.Terrain.flat(-0.5).with_box((0.0, 0.0, 0.05), (0.3, 0.1, 0.05), yaw=0.5)
               .with_heightfield(heights, cell, origin))
    w = em.MujocoWorld(SPEC, terrain)
    w.reset(position=(10.0, 10.0, 3.0))
    m, d = w.model, w.data
    rng = np.random.default_rng(1)
    box_pts = [(0.25 * math.cos(0.5), 0.25 * math.sin(0.5)), (-0.2, -0.14), (0.0, 0.08)]
    hf_pts = [(2.0 + rng.uniform(0.01, 0.99), -0.3 + rng.uniform(0.01, 0.59)) for _ in range(6)]
    geomid = np.zeros(1, np.int32)
    for x, y in box_pts + hf_pts:
        top = 2.0
        dist = mujoco.mj_ray(m, d, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
        z_mj = top - dist
        # echinus: the surface height is where the signed distance along the vertical is zero
        sd, _ = terrain.signed_distance(np.array([[x, y, z_mj]]))
        assert abs(sd[0]) < 1e-7, (x, y, z_mj, sd[0])  # MuJoCo stores hfield elevations as float32
    # and a point of the rotated box that the unrotated box would not contain
    x, y = 0.25 * math.cos(0.5), 0.25 * math.sin(0.5)
    assert abs(y) > 0.1


@pytest.mark.parametrize("kind", ["box", "heightfield"])
def test_robot_dropped_on_box_and_heightfield_rests_at_the_right_height(kind):
    """The robot dropped from 2 cm above a raised surface rests at surface + rest height - overlap,
    in MuJoCo and in echinus alike (tolerance as for the flat ground, 2 um, plus 1 um for the
    heightfield's float32 elevation storage and normalisation)."""
    top = 0.08
    if kind == "box":
        terrain = ec.Terrain.flat().with_box((0.5, 0.2, top / 2), (0.4, 0.4, top / 2), yaw=0.4)
        xy = (0.5, 0.2)
    else:
        h = np.zeros((11, 9))
        h[1:-1, 1:-1] = top  # a plateau, so the elevations are normalised over [0, top]
        terrain = ec.Terrain.heightfield(h, 0.1, (-0.5, -0.4)).with_box((0, 0, -1), (5, 5, 0.5))
        # MuJoCo collides a sphere with each triangle prism of the field: a foot within ~3 mm (the
        # overlap cap) of a triangle edge gets two contacts, i.e. twice the stiffness. Placed here,
        # each of the three stance feet is >= 21 mm from every grid line and (x - y) diagonal.
        xy = (0.064, 0.078)
    contact = ec.ContactParams()
    z_expect = top + SPEC.rest_height() - _static_overlap(contact)
    start = (xy[0], xy[1], z_expect + 0.02)
    mj, core = em.MujocoWorld(SPEC, terrain, contact), ec.World(SPEC, terrain, contact)
    mj.reset(start)
    core.reset(start)
    _settle(mj, 1.5)
    _settle(core, 1.5)
    tol = 2e-6 if kind == "box" else 3e-6
    assert mj.state.position[2] == pytest.approx(z_expect, abs=tol)
    assert core.state.position[2] == pytest.approx(z_expect, abs=tol)
    np.testing.assert_allclose(mj.state.position[:2], xy, atol=1e-4)


def test_external_wrench_and_impulse():
    w = em.MujocoWorld(SPEC, gravity=(0.0, 0.0, 0.0))
    w.reset(position=(0.0, 0.0, 1.0))
    w.apply_impulse((0.5, 0.0, 0.0), (0.0, 0.0, 0.01))
    s = w.state
    # the whole robot (spec.mass) takes the linear impulse; the 1 g leg bodies ride on their slide
    # joints (armature), which shifts the base's share by ~1e-6; they add a little rotational inertia
    assert s.velocity[0] == pytest.approx(0.5 / SPEC.mass, rel=1e-5)
    assert s.angular_velocity[2] == pytest.approx(0.01 / SPEC.inertia[2], rel=0.05)
    w.reset(position=(0.0, 0.0, 1.0))
    w.set_external_wrench(force=(0.0, 0.0, 1.0))
    w.step(np.zeros(SPEC.n_legs), int(round(0.1 / w.dt)))
    assert w.state.velocity[2] == pytest.approx(0.1 / SPEC.mass, rel=1e-6)


def test_bad_arguments_raise():
    w = em.MujocoWorld(SPEC)
    with pytest.raises(ValueError, match="leg_speeds"):
        w.step(np.zeros(3))
    with pytest.raises(ValueError, match="leg_lengths"):
        w.reset(leg_lengths=np.full(SPEC.n_legs, 1.0))
    with pytest.raises(ValueError, match="dt"):
        em.MujocoWorld(SPEC, dt=0.0)


@pytest.mark.parametrize("heading_deg", [0.0, 30.0])
def test_the_two_physics_agree_on_rolled_distance(heading_deg):
    """The same gait law (Eq. 17-19, the C++ law) at a fixed heading, from the resting pose, 6 s on
    echinus and on MuJoCo (same robot, contact, dt): the rolled distance along the heading agrees
    within 10 %. Why 10 % (docs/cross-check.md, "The agreement test"): rolling is a sequence of
    discrete tips, 12-14 cm of travel per tip cycle, and 6 s hold 1-2 of them (0.24-0.30 m), so two
    physics that disagree on one tip differ by >= 40 % (from the tilted start at 45 deg echinus stays
    propped until its stall watchdog kicks while MuJoCo tips twice: 0.085 vs 0.258 m). With the same
    tips what is left is continuous: the velocity servo's F / kv slow-down of loaded legs (2 mm/s at
    6 N: MuJoCo's first tip comes 30 ms late), the contact's added mass, no tangential spring.
    Measured: -3.7 % (0 deg) and +0.9 % (30 deg) here, -0.2 % median over the 40 s runs with equal
    tip counts. 10 % is ~3x the largest measured gap and a quarter of one tip, so it fails on a lost
    or extra tip, not on the known offsets."""
    from echinus.eval.crosscheck.metrics import gait_trace, run_metrics, start_pose
    from echinus.sim.plants import make_plant
    from echinus.sim.world import DEFAULT_DT

    h = math.radians(heading_deg)
    start = start_pose(SPEC, "face")
    out = {}
    for kind in ("nominal", "mujoco"):
        plant = make_plant(kind, SPEC, None, ec.ContactParams(), DEFAULT_DT, 0)
        out[kind] = run_metrics(SPEC, gait_trace(plant, h, 6.0, start), h)
    e, m = out["nominal"], out["mujoco"]
    assert e["tips"] >= 1 and e["distance_m"] > 0.15  # the scenario really rolls (not a stall)
    assert m["distance_m"] == pytest.approx(e["distance_m"], rel=0.10), (e["distance_m"], m["distance_m"])


@pytest.mark.parametrize("hfield_files", [False, True])
def test_export_mjcf_opens_from_its_path(tmp_path, monkeypatch, hfield_files):
    """export_mjcf writes a file that MjModel.from_xml_path (the loader of ``python -m mujoco.viewer
    --mjcf=FILE``) opens by absolute and relative path, also after moving the folder; heightfields
    inline or as binary files beside it give the same model."""
    hf = np.random.default_rng(0).uniform(0.0, 0.04, (9, 7))
    terrain = ec.Terrain.flat(-0.01).with_box((1.0, 0.0, 0.05), (0.2, 0.1, 0.05), yaw=0.3).with_heightfield(
        hf, 0.1, (-2.0, -1.0))
    p = em.export_mjcf(tmp_path / "sub" / "robot.xml", SPEC, terrain, ec.ContactParams(), 1e-3,
                       hfield_files=hfield_files)
    assert p == tmp_path / "sub" / "robot.xml" and p.is_file()
    assert (tmp_path / "sub" / "robot.hfield2.bin").is_file() == hfield_files
    ref = em.build_model(SPEC, terrain, ec.ContactParams(), 1e-3)
    monkeypatch.chdir(tmp_path)
    moved = tmp_path / "moved"
    (tmp_path / "sub").rename(moved)
    for where in (str(moved / "robot.xml"), "moved/robot.xml"):
        m = mujoco.MjModel.from_xml_path(where)
        assert (m.nq, m.nu, m.ngeom, m.nhfield, m.opt.timestep) == (ref.nq, ref.nu, ref.ngeom, 1, 1e-3)
        np.testing.assert_array_equal(m.hfield_data, ref.hfield_data)
        np.testing.assert_array_equal(m.geom_solref, ref.geom_solref)
    from mujoco import viewer

    m, d, _ = viewer._file_loader(str(moved / "robot.xml"))()  # what the viewer runs before its window opens
    mujoco.mj_step(m, d, 10)
    assert np.all(np.isfinite(d.qpos))
