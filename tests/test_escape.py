"""The escape of the omni law (GaitParams.escape_*, docs/gait.md "Escape"): it frees a dead point that the
heading kicks do not, switched off it is the law before it bit for bit, and the NumPy reference equals the
compiled law with escapes firing in the physics."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

import echinus as ec
from echinus import _core
from echinus.control import reference
from echinus.control.controller import core_gait_params
from echinus.control.gait import Gait, GaitParams

SPEC = ec.RobotSpec.paper12()
# A dead point met climbing a 5 deg slope (the terrain benchmark's slope generator, uphill along the route,
# nominal plant; recorded from the closed loop at t = 45 s, rounded): the robot stands on its front leg 8
# (retracted, nearly vertical, its foot 4 cm ahead of the centre) and the two rear pushers 3 and 9 at
# full stroke; rolled 0.9 m up, then no further in 30 s.
SLOPE = math.radians(5.0)
TERRAIN = ec.Terrain.plane((-math.sin(SLOPE), 0.0, math.cos(SLOPE)), -math.sin(SLOPE) * 0.35)
P0 = (0.8903, 0.0004, 0.2528)
Q0 = (-0.574145, 0.089096, 0.811201, 0.066118)
L0 = (0.40592, 0.20592, 0.24008, 0.40592, 0.20592, 0.20592, 0.40592, 0.20592, 0.20592, 0.39416, 0.23, 0.20592)
STEPS, DT = 20, 5e-4  # 100 Hz control, as the IMU


def _dead_point() -> ec.World:
    w = ec.World(SPEC, terrain=TERRAIN, dt=DT)
    w.reset(position=P0, orientation=np.array(Q0) / np.linalg.norm(Q0), leg_lengths=L0)
    w.step(np.zeros(SPEC.n_legs), n=2000)  # 1 s to settle with the legs still
    return w


def _compiled(params: GaitParams, seconds: float) -> dict[str, np.ndarray]:
    w = _dead_point()
    return w.run_gait(_core.GaitState(), core_gait_params(params, SPEC), 0.0, STEPS, int(round(seconds * 100)))


def test_escape_frees_a_dead_point_on_a_climb_that_the_kicks_do_not() -> None:
    # Heading straight up the slope for 60 s. Without the escape the watchdog kicks 45 deg left and right
    # every ~5 s; a kick rolls the body up to ~4 cm sideways and it settles back on the same three feet
    # (the two kicks undo each other): it ends within 2 cm of where it stood. With it (the default), the
    # third stall turns 90 deg for 4 s, the body tips over the edge of its front and one rear foot, and
    # the law climbs on: more than 0.4 m further up (0.61 m measured).
    off, on = _compiled(GaitParams(escape_kicks=0), 60.0), _compiled(GaitParams(), 60.0)
    start = _dead_point().state.position
    moved_off = off["position"][:, :2] - start[:2]
    assert np.max(np.linalg.norm(moved_off, axis=1)) < 0.06 and np.linalg.norm(moved_off[-1]) < 0.02
    gain = on["position"][-1, 0] - start[0]
    assert gain > 0.4
    # rolling up the slope, not sliding: the centre rose with it (z gain ~ x gain * tan 5 deg)
    assert on["position"][-1, 2] - start[2] > 0.5 * gain * math.tan(SLOPE)


@pytest.mark.fp_sensitive
def test_numpy_law_equals_the_compiled_law_with_escapes_in_the_physics() -> None:
    # The same dead point for 20 s (two kicks, then escapes, one with its legs retracting first): the
    # NumPy reference driving the same World call by call gives the compiled run bit for bit.
    for params in (GaitParams(), GaitParams(escape_kicks=1, escape_retract=1.5, escape_angle_deg=120.0)):
        ref = _compiled(params, 20.0)
        w = _dead_point()
        law = Gait(SPEC, params)
        cmds, pos, escaped = [], [], False
        for _ in range(2000):
            u = law(w.state.orientation, 0.0, STEPS * w.dt)
            escaped |= bool(law.state.escape[0])
            w.step(u, n=STEPS)
            cmds.append(u)
            pos.append(w.state.position)
        assert escaped
        np.testing.assert_array_equal(np.asarray(cmds), ref["commands"])
        np.testing.assert_array_equal(np.asarray(pos), ref["position"])


def _attitudes():
    """The scripted attitude sequence (call k: attitude, heading, camera kick?): rolls about drifting axes,
    freezes (stalls, the law's own kicks), heading steps, and camera kicks (engine.hpp GaitDrive::kick).
    Python float arithmetic and math.sqrt only (no BLAS norm): the same bits on every machine."""
    rng = np.random.default_rng(11)
    q = (1.0, 0.0, 0.0, 0.0)
    for k in range(3000):
        if (k // 150) % 4 == 1:  # rolling about a wandering horizontal axis: q <- (1, a0, a1, 0) q
            a0, a1 = (0.02 * x for x in rng.normal(size=2).tolist())
            w, x, y, z = q
            q = (w - a0 * x - a1 * y, x + a0 * w - a1 * z, y + a1 * w + a0 * z, z + a0 * y - a1 * x)
            n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
            q = (q[0] / n, q[1] / n, q[2] / n, q[3] / n)
        yield np.array(q), 0.3 * ((k // 400) % 3), k % 700 == 650


def _trace(h: object, u: np.ndarray, kick_time: float, still_time: float, sign: float, progress: float) -> None:
    h.update(np.asarray(u, dtype=np.float64).tobytes())  # type: ignore[attr-defined]
    h.update(np.array([kick_time, still_time, sign, progress], dtype=np.float64).tobytes())  # type: ignore[attr-defined]


def _numpy_trace(params: GaitParams) -> str:
    """sha256 of the NumPy law's commands and watchdog state on _attitudes()."""
    g = Gait(SPEC, params)
    h = hashlib.sha256()
    for q, heading, kick in _attitudes():
        u = g(q, heading, 0.02)
        if kick:
            reference.kick(g.state, params)
        st = g.state
        _trace(h, u, st.kick_time[0], st.still_time[0], st.sign[0], st.progress[0])
    return h.hexdigest()


def _compiled_trace(params: GaitParams) -> str:
    """The same with the compiled law (gait.hpp via _core.gait_step; C++ and libm only). A camera kick with
    the escape off is GaitDrive::kick's: the sign flips, a kick of kick_duration, stall and progress reset."""
    assert params.escape_kicks == 0 and params.dead_stalls == 0
    st, cp, dirs = _core.GaitState(), core_gait_params(params, SPEC), np.ascontiguousarray(SPEC.leg_directions)
    h = hashlib.sha256()
    for q, heading, kick in _attitudes():
        u = _core.gait_step(st, cp, dirs, q, heading, 0.02)
        if kick and st.kick_time <= 0.0:
            st.sign, st.kick_time, st.still_time, st.progress = -st.sign, params.kick_duration, 0.0, 0.0
        _trace(h, u, st.kick_time, st.still_time, st.sign, st.progress)
    return h.hexdigest()


@pytest.mark.fp_sensitive
def test_escape_off_is_the_law_before_it() -> None:
    # escape_kicks = 0 must be the law of protocol 3 exactly. The golden is the compiled law's trace at
    # fd3a12d^, the commit before the escape (C++ and libm only: the same on every x86-64 machine, unlike a
    # digest of NumPy output); the NumPy reference gives the same trace in this process, and the other
    # escape parameters are then ignored.
    want = "32b610e4066cb955b471433c4bfe5f6985e8567a6b86184f2147cc4a866a245d"
    off = GaitParams(escape_kicks=0)
    assert _compiled_trace(off) == want
    assert _numpy_trace(off) == want
    assert _numpy_trace(GaitParams(escape_kicks=0, escape_angle_deg=30.0, escape_duration=7.0, escape_retract=7.0,
                                   escape_gain=3.0)) == want
    assert _numpy_trace(GaitParams()) != want  # the default escape does fire on this sequence


@pytest.mark.fp_sensitive
def test_compiled_closed_loop_equals_the_reference_with_escapes_and_camera_kicks() -> None:
    # The closed loop of Fig. 7 (tracker, IMU and camera noise, the camera's stall watchdog, whose kicks
    # go through the same escape rule: engine.hpp GaitDrive::kick / reference.kick) started at the
    # dead point, on the prototype plant: the compiled loop and the Python reference agree bit for bit
    # over 25 s in which escapes fire.
    from echinus.control.controller import ClosedLoopController
    from echinus.control.loop import run_closed_loop
    from echinus.control.routes import Route
    from echinus.control.sensors import SensorConfig
    from echinus.sim.plants import make_plant

    path = Route.polyline([[P0[0], P0[1]], [P0[0] + 1.5, P0[1]]])
    params = GaitParams(escape_kicks=1, escape_retract=0.5)
    init = {"position": P0, "orientation": np.array(Q0) / np.linalg.norm(Q0), "leg_lengths": L0}
    runs = []
    for fast in (True, False):
        plant = make_plant("prototype", SPEC, terrain=TERRAIN, seed=4)
        ctl = ClosedLoopController(SPEC, path, params)
        runs.append(run_closed_loop(plant, ctl, SensorConfig(), 25.0, 4, fast=fast, initial=init))
        if not fast:
            assert ctl.law.state.fails[0] >= 1  # the escape rule ran
    a, b = runs
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu", "camera"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.outcome == b.outcome and a.progress == b.progress
