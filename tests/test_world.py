"""Physics of the simulator against analytic cases, invariances and itself (issue: physics core)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

import echinus as ec
from echinus.util.quat import rotation_between

G = 9.81


def quat_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (w, x, y, z)


def zero(spec: ec.RobotSpec) -> np.ndarray:
    return np.zeros(spec.n_legs)


def scripted_tip(world: ec.World, seconds: float, heading: float = 0.0) -> list[np.ndarray]:
    """Open-loop roll along ``heading`` [rad]: extend the lower legs behind the centre, retract the
    others, re-decided every 20 ms from the true attitude (a crude gait; it tips the robot over once
    before it reaches a dead point). Returns the centre positions every 20 ms."""
    spec = world.robot
    h = np.array([math.cos(heading), math.sin(heading), 0.0])
    n = round(0.02 / world.dt)
    out = []
    for _ in range(round(seconds / 0.02)):
        R = Rotation.from_quat(np.roll(world.state.orientation, -1)).as_matrix()
        d = spec.leg_directions @ R.T
        u = np.where((d @ h < -0.2) & (d[:, 2] < 0.3), spec.leg_speed, -spec.leg_speed)
        world.step(u, n)
        out.append(world.state.position.copy())
    return out


def test_rest_on_three_legs_matches_geometry_minus_static_overlap() -> None:
    spec = ec.RobotSpec.paper12()
    c = ec.ContactParams()
    w = ec.World(spec, contact=c)
    w.step(zero(spec), round(5.0 / w.dt))
    s = w.state
    # The three stance legs are 37.38 deg from the vertical (the paper, Sec. 2).
    stance = np.flatnonzero(np.abs(s.contact_forces[:, 2]) > 0)
    assert stance.size == 3
    angles = np.degrees(np.arccos(-spec.leg_directions[stance, 2]))
    np.testing.assert_allclose(angles, 37.377, atol=0.01)
    overlap = spec.rest_height() - s.position[2]
    expected = spec.mass * G / 3.0 / c.k_n  # weight share over k_n (~0.3 mm)
    assert overlap == pytest.approx(expected, rel=0.01)
    # Forces balance the weight; axial loads are the weight share times cos(37.38 deg).
    assert s.contact_forces[:, 2].sum() == pytest.approx(spec.mass * G, rel=1e-9)
    np.testing.assert_allclose(s.leg_loads[stance], spec.mass * G / 3 * math.cos(math.radians(37.377)), rtol=1e-3)


def _drop_restitution(dt: float) -> float:
    spec = ec.RobotSpec.paper12()
    R = rotation_between(spec.leg_directions[0], np.array([0.0, 0.0, -1.0]))  # one leg straight down
    w = ec.World(spec, contact=ec.ContactParams(), dt=dt)
    L = spec.leg_length_min
    v_in = 0.5
    w.reset(position=(0, 0, L + 1e-9), orientation=quat_from_matrix(R), velocity=(0, 0, -v_in))
    prev_z, prev_v = w.state.position[2], w.state.velocity[2]
    for _ in range(round(0.5 / dt)):
        w.step(zero(spec), 1)
        z, vz = w.state.position[2], w.state.velocity[2]
        if prev_z < L <= z and vz > 0:  # contact just opened: interpolate the crossing
            f = (L - prev_z) / (z - prev_z)
            return (prev_v + f * (vz - prev_v)) / v_in
        prev_z, prev_v = z, vz
    raise AssertionError("no rebound")


def _ode_restitution() -> float:
    """The one-contact ODE m x'' = max(0, k_n d - c_n x') - m g, d = -x (no tension), to separation."""
    spec, c = ec.RobotSpec.paper12(), ec.ContactParams()

    def f(_t: float, y: np.ndarray) -> list[float]:
        x, v = y
        fn = max(c.k_n * -x - c.c_n * v, 0.0) if x < 0 else 0.0
        return [v, fn / spec.mass - G]

    def sep(_t: float, y: np.ndarray) -> float:
        return float(y[0])

    sep.terminal = True  # type: ignore[attr-defined]
    sep.direction = 1  # type: ignore[attr-defined]
    sol = solve_ivp(f, (0, 1), [-1e-12, -0.5], events=sep, rtol=1e-12, atol=1e-14, max_step=1e-5)
    return float(sol.y_events[0][0][1] / 0.5)


def test_symmetric_drop_rebound_matches_one_contact_ode() -> None:
    ref = _ode_restitution()
    # A contact with no tension rebounds more than exp(-pi zeta / sqrt(1 - zeta^2)) says.
    assert 0.3 < ref < 0.6
    e_fine = _drop_restitution(1e-4)
    assert e_fine == pytest.approx(ref, rel=0.02)
    # The explicit damper lags by one step: at the default dt the rebound is ~3 % high (docs/model.md);
    # the error shrinks with dt.
    e_default = _drop_restitution(ec.DEFAULT_DT)
    assert e_default == pytest.approx(ref, rel=0.05)
    assert abs(e_fine - ref) < abs(e_default - ref)


def _on_slope(angle_deg: float, seconds: float) -> tuple[np.ndarray, np.ndarray, float]:
    spec = ec.RobotSpec.paper12()
    a = math.radians(angle_deg)
    w = ec.World(spec, ec.Terrain.slope(angle_deg), ec.ContactParams().replace(mu_s=0.2))
    # Face-down pose tilted with the slope: the three stance feet on the incline.
    w.reset(position=(0, 0, spec.rest_height() / math.cos(a) + 1e-3),
            orientation=(math.cos(a / 2), 0, math.sin(a / 2), 0))
    w.step(zero(spec), round(0.5 / w.dt))  # land and settle
    p0, v0, t0 = w.state.position.copy(), w.state.velocity.copy(), w.time
    w.step(zero(spec), round(seconds / w.dt))
    return w.state.position - p0, w.state.velocity - v0, w.time - t0


def test_no_creep_on_8_degree_slope_with_mu_02() -> None:
    disp, _, _ = _on_slope(8.0, 2.0)
    assert np.linalg.norm(disp) < 1e-3  # tan(8 deg) = 0.14 < 0.2: static friction holds


def test_slides_on_15_degree_slope_at_coulomb_acceleration() -> None:
    dv, dt_total = _on_slope(15.0, 1.0)[1:]
    a = math.radians(15.0)
    acc = np.linalg.norm(dv) / dt_total
    assert acc == pytest.approx(G * (math.sin(a) - 0.2 * math.cos(a)), rel=0.03)


def test_bit_identical_for_same_inputs() -> None:
    def run() -> ec.State:
        w = ec.World(seed=3)
        w.reset(orientation=(0.9, 0.1, -0.3, 0.2) / np.linalg.norm((0.9, 0.1, -0.3, 0.2)))
        scripted_tip(w, 3.0)
        return w.state

    a, b = run(), run()
    for name in ("position", "orientation", "velocity", "angular_velocity", "leg_lengths", "contact_forces"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_scene_rotated_about_vertical_gives_rotated_trajectory() -> None:
    spec = ec.RobotSpec.paper12()
    q0 = np.array([0.95, 0.05, -0.2, 0.1])
    q0 /= np.linalg.norm(q0)
    phi = 0.7
    Rz = Rotation.from_euler("z", phi)

    def run(rot: Rotation) -> ec.State:
        w = ec.World(spec)
        q = rot * Rotation.from_quat(np.roll(q0, -1))
        w.reset(position=rot.apply((0.1, 0.2, 0.25)), orientation=np.roll(q.as_quat(), 1),
                velocity=rot.apply((0.05, 0.0, 0.0)))
        scripted_tip(w, 2.0, heading=float(rot.as_euler("zyx")[0]))
        return w.state

    a, b = run(Rotation.identity()), run(Rz)
    np.testing.assert_allclose(b.position, Rz.apply(a.position), atol=1e-9)
    np.testing.assert_allclose(b.velocity, Rz.apply(a.velocity), atol=1e-9)
    np.testing.assert_allclose(b.leg_lengths, a.leg_lengths, atol=1e-9)
    qa = Rz * Rotation.from_quat(np.roll(a.orientation, -1))
    assert (qa.inv() * Rotation.from_quat(np.roll(b.orientation, -1))).magnitude() < 1e-8
    assert np.linalg.norm(a.position[:2] - (0.1, 0.2)) > 0.05  # it really moved


def test_batch_equals_single_worlds_exactly() -> None:
    spec = ec.RobotSpec.paper12()
    rng = np.random.default_rng(0)
    worlds = []
    for _ in range(5):
        w = ec.World(spec)
        q = rng.normal(size=4)
        w.reset(position=(0, 0, 0.45), orientation=q / np.linalg.norm(q))
        worlds.append(w)
    batch = ec.BatchWorld(worlds, threads=2)
    u = rng.uniform(-spec.leg_speed, spec.leg_speed, size=(5, spec.n_legs))
    for _ in range(10):
        batch.step(u, 200)
        for i, w in enumerate(worlds):
            w.step(u[i], 200)
    for i, w in enumerate(worlds):
        bw = batch.world(i).state
        assert np.array_equal(bw.position, w.state.position)
        assert np.array_equal(bw.orientation, w.state.orientation)
        assert np.array_equal(bw.leg_lengths, w.state.leg_lengths)
    np.testing.assert_array_equal(batch.positions()[2], worlds[2].state.position)
    np.testing.assert_array_equal(batch.leg_lengths(), [w.state.leg_lengths for w in worlds])


def test_world_step_refuses_bad_speeds_without_stepping() -> None:
    w = ec.World()
    u = np.zeros(w.robot.n_legs)
    u[7] = np.inf  # a float64 (N,) array: the fast path, finiteness checked in the core
    with pytest.raises(ec.ConfigError, match=r"leg_speeds\[7\] = inf must be finite"):
        w.step(u, 10)
    with pytest.raises(ec.ConfigError, match="expected length 12"):
        w.step(np.zeros(11), 10)
    with pytest.raises(ec.ConfigError, match="n = 2.5 is not an integer"):
        w.step(np.zeros(12), 2.5)
    assert w.time == 0.0
    w.step([0.0] * 12, 10)  # a list: the checked path
    assert w.time == pytest.approx(10 * ec.DEFAULT_DT)


def test_batch_refuses_bad_speeds_before_stepping_any_world() -> None:
    spec = ec.RobotSpec.paper12()
    batch = ec.BatchWorld([ec.World(spec) for _ in range(3)], threads=2)
    before = batch.positions().copy()
    u = np.zeros((3, spec.n_legs))
    u[1, 4] = np.nan  # a C-ordered float64 array: the fast path, checked in the core
    with pytest.raises(ec.ConfigError, match=r"leg_speeds\[1, 4\] = nan must be finite"):
        batch.step(u, 10)
    with pytest.raises(ec.ConfigError, match="has 2 rows; the batch has 3"):
        batch.step(np.zeros((2, spec.n_legs)), 10)
    with pytest.raises(ec.ConfigError, match="n = -1"):
        batch.step(np.zeros((3, spec.n_legs)), -1)
    np.testing.assert_array_equal(batch.positions(), before)
    batch.step(np.zeros(spec.n_legs), 10)  # (N,): every world alike, via the checked path
    assert batch.world(2).time == pytest.approx(10 * ec.DEFAULT_DT)


def test_halving_dt_changes_rolled_distance_by_under_one_percent() -> None:
    # Compare the whole roll, not just where it ends: the centre's path every 20 ms through a tip.
    def path(dt: float) -> np.ndarray:
        w = ec.World(dt=dt)
        return np.array(scripted_tip(w, 12.0))[:, :2]

    p1, p2 = path(ec.DEFAULT_DT), path(ec.DEFAULT_DT / 2)
    rolled = float(np.linalg.norm(p2[-1]))
    assert rolled > 0.2  # one face-to-face tip
    assert np.max(np.linalg.norm(p1 - p2, axis=1)) / rolled < 0.01


def test_quaternion_stays_normalised() -> None:
    w = ec.World()
    w.reset(position=(0, 0, 0.6), angular_velocity=(3.0, -2.0, 1.0))
    scripted_tip(w, 2.0)
    assert np.linalg.norm(w.state.orientation) == pytest.approx(1.0, abs=1e-14)


def test_leg_follows_command_and_stops_at_the_stroke_end() -> None:
    spec = ec.RobotSpec.paper12()
    w = ec.World(spec)
    w.reset(position=(0, 0, 2.0))  # in the air, free fall: no load
    u = np.zeros(12)
    u[5] = 1.0  # above the leg speed: clamped
    w.step(u, round(1.0 / w.dt))
    assert w.state.leg_lengths[5] == pytest.approx(spec.leg_length_min + spec.leg_speed, rel=1e-9)
    assert w.state.leg_rates[5] == pytest.approx(spec.leg_speed, rel=1e-9)
    w.step(u, round(4.0 / w.dt))
    assert w.state.leg_lengths[5] == spec.leg_length_max
    assert w.state.leg_rates[5] == 0.0


def test_stance_leg_stalls_when_the_load_exceeds_the_force_limit() -> None:
    # A heavy robot (60 N per stance leg, axial ~48 N > 25 N) cannot push itself up.
    heavy = ec.RobotSpec.paper12()
    heavy = ec.RobotSpec(**{**heavy.__dict__, "mass": 18.0, "backdrive_force": 100.0})
    w = ec.World(heavy, contact=ec.ContactParams(k_n=2e5, c_n=800.0))
    w.step(np.zeros(12), round(1.0 / w.dt))
    stance = np.flatnonzero(w.state.leg_loads > 1.0)
    assert stance.size == 3 and np.all(w.state.leg_loads[stance] > heavy.force_limit)
    u = np.zeros(12)
    u[stance] = heavy.leg_speed
    w.step(u, round(1.0 / w.dt))
    np.testing.assert_allclose(w.state.leg_lengths[stance], heavy.leg_length_min, atol=1e-12)
    # The light robot does lift itself (load ~4.7 N).
    w2 = ec.World()
    w2.step(np.zeros(12), round(1.0 / w2.dt))
    stance2 = np.flatnonzero(w2.state.leg_loads > 1.0)
    u2 = np.zeros(12)
    u2[stance2] = w2.robot.leg_speed
    z0 = w2.state.position[2]
    w2.step(u2, round(1.0 / w2.dt))
    assert w2.state.position[2] - z0 > 0.03


def test_backdrive_pushes_an_overloaded_leg_in() -> None:
    heavy = ec.RobotSpec.paper12()
    heavy = ec.RobotSpec(**{**heavy.__dict__, "mass": 18.0})
    w = ec.World(heavy, contact=ec.ContactParams(k_n=2e5, c_n=800.0))
    legs = np.full(12, heavy.leg_length_min + 0.1)
    w.reset(position=(0, 0, heavy.rest_height() + 0.1 * 0.79), leg_lengths=legs)
    w.step(np.zeros(12), round(1.0 / w.dt))  # loaded above the back-drive force: the legs yield
    assert np.min(w.state.leg_lengths) < heavy.leg_length_min + 0.1 - 0.01


def test_external_impulse_changes_momentum() -> None:
    w = ec.World()
    w.reset(position=(0, 0, 3.0))
    w.apply_impulse((1.8196 * 0.5, 0.0, 0.0))
    assert w.state.velocity[0] == pytest.approx(0.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"dt": 0.5}, "dt"),
    ],
)
def test_bad_world_arguments(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ec.World(**kwargs)  # type: ignore[arg-type]


def test_bad_reset_and_step_arguments() -> None:
    w = ec.World()
    with pytest.raises(ValueError, match="leg_speeds"):
        w.step(np.zeros(11))
    with pytest.raises(ValueError, match=r"leg_speeds\[3\]"):
        w.step(np.array([0, 0, 0, np.nan] + [0] * 8))
    with pytest.raises(ValueError, match="orientation.*norm"):
        w.reset(orientation=(1.0, 0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"leg_lengths\[2\] = 0.5 is outside the allowed range \[0.20592, 0.40592\] m"):
        w.reset(leg_lengths=[0.3, 0.3, 0.5] + [0.3] * 9)
    with pytest.raises(ValueError, match="position"):
        w.reset(position=(0, 0))


def test_non_finite_simulation_raises_with_time_and_leg() -> None:
    w = ec.World(robot=ec.RobotSpec.fibonacci(12, inertia=np.array([0.01, 0.02, 0.025])))
    w.reset(position=(0, 0, 1.0))
    w.set_external_wrench(torque=(1e300, 1e300, 1e300))  # the spin overflows within the call
    with pytest.raises(ec.SimulationError, match=r"t = .* s \(leg \d+"):
        w.step(np.zeros(12), 10)


def test_huge_initial_spin_is_blamed_on_the_start_not_on_dt() -> None:
    w = ec.World(robot=ec.RobotSpec.fibonacci(12, inertia=np.array([0.01, 0.02, 0.025])))
    w.reset(position=(0, 0, 1.0), angular_velocity=(1e160, 1e160, 1e160))
    with pytest.raises(ec.SimulationError, match="initial velocity") as e:
        w.step(np.zeros(12), 10)
    assert "reduce dt" not in str(e.value)
