"""The law's traverse (GaitParams.traverse_*, docs/gait.md "Traverse"): on a plane steeper than
traverse_grade it turns the heading off the fall line to where the grade along it is traverse_grade, on the
nearer side, switching sides through the fall line; on flatter ground it does nothing; the NumPy reference
equals the compiled law (alone and under the policy) bit for bit, in the physics too; bad values are refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

import echinus as ec
from echinus import _core
from echinus.control.controller import ClosedLoopController, core_gait_params
from echinus.control.gait import Gait, GaitParams, GaitState, traverse
from echinus.control.loop import run_closed_loop
from echinus.control.policy import NB, PolicyLaw, PolicyParams, core_policy_params
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.model.terrain_gen import sunk_plane
from echinus.sim.plants import make_plant
from echinus.util.quat import quat_mul
from echinus.util.validation import ConfigError

SPEC = ec.RobotSpec.paper12()
ON = GaitParams(traverse_grade_deg=3.0, traverse_rate_deg=20.0, traverse_filter=1.0)


def _face_down() -> np.ndarray:
    """An attitude resting on a face: the three legs nearest the body direction of leg 0 + two neighbours
    point down, their face level (the plane through their tips is horizontal at equal lengths)."""
    d = SPEC.leg_directions
    near = np.argsort(-(d @ d[0]))[:3]  # leg 0 and its two nearest neighbours: a face (63 deg apart)
    nf = d[near].sum(axis=0)
    nf /= np.linalg.norm(nf)
    axis = np.cross(nf, [0.0, 0.0, -1.0])  # the rotation taking nf to straight down
    ang = math.acos(float(np.clip(-nf[2], -1.0, 1.0)))
    axis /= np.linalg.norm(axis)
    return np.array([math.cos(ang / 2), *(math.sin(ang / 2) * axis)])


def _tilted(slope_deg: float, uphill_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The face-down attitude tilted so that the face lies on a plane rising by slope_deg towards
    uphill_deg; and that plane's upward unit normal."""
    a, u = math.radians(slope_deg), math.radians(uphill_deg)
    axis = np.array([-math.sin(u), math.cos(u), 0.0])  # horizontal, across the fall line
    qt = np.array([math.cos(-a / 2), *(math.sin(-a / 2) * axis)])
    q = quat_mul(qt, _face_down())
    return q / np.linalg.norm(q), np.array([-math.sin(a) * math.cos(u), -math.sin(a) * math.sin(u), math.cos(a)])


def _grade_deg(n: np.ndarray, h: float) -> float:
    """The grade [deg] of the plane with upward normal n along the heading h."""
    return math.degrees(math.atan(-(math.cos(h) * n[0] + math.sin(h) * n[1]) / n[2]))


def _hold(q: np.ndarray, psi: float, seconds: float, p: GaitParams = ON, dt: float = 0.01) -> tuple[GaitState, list]:
    """Step 0 alone at a fixed attitude, every leg held retracted: the estimate is the face's plane."""
    st = GaitState.zeros(1)
    hs = []
    for _ in range(int(round(seconds / dt))):
        st.ext[:] = 0.0
        hs.append(float(traverse(st, p, SPEC, q[None, :], np.array([psi]), dt)[0]))
    return st, hs


def test_the_ground_estimate_is_the_support_plane() -> None:
    q, n = _tilted(8.0, 30.0)
    st, _ = _hold(q, 0.0, 20.0)
    g = st.ground[0] / np.linalg.norm(st.ground[0])
    assert math.degrees(math.acos(float(np.clip(g @ n, -1.0, 1.0)))) < 1e-6  # 20 time constants: converged


@pytest.mark.parametrize(("slope", "psi_deg"), [(6.0, 5.0), (10.0, -5.0), (10.0, 0.0)])
def test_on_a_steep_plane_it_climbs_at_the_grade_on_the_nearer_side(slope: float, psi_deg: float) -> None:
    # Uphill along +x; the commanded heading psi_deg off it. It settles where the grade along the heading is
    # traverse_grade, cos(theta) = tan(grade) / tan(slope) off the fall line, within one turn step
    # (20 deg/s x 10 ms) of chatter; on the side psi already leans to (psi = 0: the right, trav < 0).
    q, n = _tilted(slope, 0.0)
    st, hs = _hold(q, math.radians(psi_deg), 30.0)
    theta = math.degrees(math.acos(math.tan(math.radians(3.0)) / math.tan(math.radians(slope))))
    tail = [math.degrees(h) for h in hs[-300:]]
    assert max(abs(abs(t) - theta) for t in tail) < 0.5
    assert all((t > 0) == (psi_deg > 0) for t in tail)
    assert max(abs(_grade_deg(n, math.radians(t)) - 3.0) for t in tail) < 0.2


def test_below_the_grade_and_on_flat_ground_it_does_nothing() -> None:
    for slope, up in ((0.0, 0.0), (2.9, 0.0), (8.0, 90.0), (8.0, 180.0)):  # flat, gentle, across, downhill
        q, _ = _tilted(slope, up)
        st, hs = _hold(q, 0.0, 10.0)
        assert hs == [0.0] * len(hs) and float(st.trav[0]) == 0.0, (slope, up)


def test_off_the_route_it_switches_sides_through_the_fall_line() -> None:
    # The tracker's heading swung 40 deg left of the fall line (the robot far right of the route, on a right
    # traverse 71.7 deg off the fall line, 111.7 deg off psi > traverse_switch = 100): the side flips and the
    # heading turns left through straight uphill (never through downhill) to the left traverse, 72.7 deg off.
    q, n = _tilted(10.0, 0.0)
    st = GaitState.zeros(1)
    psi = math.radians(40.0)
    st.trav[:] = math.radians(-111.7)
    st.tside[:] = -1.0
    seen = []
    for _ in range(1500):
        st.ext[:] = 0.0
        seen.append(float(traverse(st, ON, SPEC, q[None, :], np.array([psi]), 0.01)[0]))
    deg = np.degrees(seen)
    assert float(st.tside[0]) == 1.0 and deg.min() > -75.0 and deg.max() < 75.0  # through 0, not 180
    theta = math.degrees(math.acos(math.tan(math.radians(3.0)) / math.tan(math.radians(10.0))))
    assert abs(deg[-1] - theta) < 0.5 and deg[0] < -70.0


def _walk(rng: np.random.Generator, k: int, tilt_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Attitudes wandering about a face-down pose on a plane tilted by tilt_deg, and headings near uphill."""
    q0, _ = _tilted(tilt_deg, 20.0)
    q = np.empty((k, 4))
    cur = q0.copy()
    for i in range(k):
        cur = cur + rng.normal(0, 0.004, 4) * (0.0 if 200 < i < 600 else 1.0)  # a still spell: kicks as well
        q[i] = cur / np.linalg.norm(cur)
    return q, math.radians(20.0) + np.cumsum(rng.normal(0, 0.01, k))


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_law_equals_the_numpy_reference_with_the_traverse(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, h = _walk(rng, 1500, 9.0)
    law = Gait(SPEC, ON)
    st = _core.GaitState()
    cp = core_gait_params(ON, SPEC)
    d = np.ascontiguousarray(SPEC.leg_directions)
    trav = []
    for qi, hi in zip(q, h, strict=True):
        np.testing.assert_array_equal(_core.gait_step(st, cp, d, qi, float(hi), 0.01), law(qi, hi, 0.01))
        assert st.trav == float(law.state.trav[0])
        np.testing.assert_array_equal(np.asarray(st.ground), law.state.ground[0])
        trav.append(st.trav)
    assert np.ptp(trav) > math.radians(30.0)  # the traverse did turn the heading


def test_compiled_policy_equals_the_python_reference_with_the_traverse() -> None:
    rng = np.random.default_rng(4)
    sig = ("one", "uphill", "stall", "kick")
    pol = PolicyParams(sig, 0.4, 2.0, tuple(rng.normal(0, 0.4, NB * 4)), tuple(rng.normal(0, 0.4, NB * 4)), ON,
                       (0.1, 1.0, 0.2, 0.6), 1.5)
    q, h = _walk(rng, 1200, 9.0)
    uc, gc = _core.policy_rollout(core_policy_params(pol, SPEC), np.ascontiguousarray(SPEC.leg_directions), q, h,
                                  0.01)
    law = PolicyLaw(SPEC, pol)
    up, gp, trav = [], [], []
    for qi, hi in zip(q, h, strict=True):
        up.append(law(qi, hi, 0.01))
        gp.append(law.slope)
        trav.append(float(law.state.trav[0]))
    np.testing.assert_array_equal(uc, np.array(up))
    np.testing.assert_array_equal(gc, np.array(gp))
    assert np.ptp(trav) > math.radians(30.0)


def test_compiled_loop_equals_the_python_loop_on_a_slope() -> None:
    # The closed loop up an 8 deg plane on the prototype plant, 25 s: the traverse fires (the heading runs
    # tens of degrees off the route), and the compiled loop equals the Python reference on every record.
    runs = []
    for fast in (True, False):
        plant = make_plant("prototype", SPEC, seed=3, terrain=sunk_plane(8.0))
        ctl = ClosedLoopController(SPEC, Route.line(3.0), gait=ON)
        runs.append(run_closed_loop(plant, ctl, SensorConfig().scaled(getattr(plant, "noise_scale", 1.0)), 25.0, 3,
                                    fast=fast, initial={"position": (0.0, 0.0, SPEC.rest_height())}))
    a, b = runs
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    xy = a.position[:, :2] - a.position[0, :2]
    travel = np.degrees(np.arctan2(np.diff(xy[::100, 1]), np.diff(xy[::100, 0])))
    assert np.max(np.abs(travel)) > 30.0  # it left the fall line (the route is straight up +x)


def test_bad_traverse_values_are_refused() -> None:
    for key, val in (("traverse_grade_deg", 45.0), ("traverse_grade_deg", -1.0), ("traverse_rate_deg", 0.0),
                     ("traverse_switch_deg", 180.0), ("traverse_switch_deg", 0.0), ("traverse_filter", 0.0)):
        with pytest.raises(ConfigError, match=key):
            GaitParams(**{key: val})
    with pytest.raises(ConfigError, match="traverse_filter"):
        GaitParams.from_dict({"traverse_filter": -2.0}, "run.toml")
    assert core_gait_params(ON, SPEC).valid()  # the compiled check agrees
    bad = core_gait_params(ON, SPEC)
    bad.traverse_filter = 0.0
    assert not bad.valid()
