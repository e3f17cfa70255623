"""The Plant protocol (echinus.sim.plant), one test for the three plants that implement it: the echinus
World, MuJoCo (skipped without the mujoco extra) and the SIL plant (the firmware on simavr; skipped
without avr-gcc / libsimavr, as tests/test_sil.py). Each must be a Plant, rest on three legs at the same
height, move a leg by v t for a command v held t, report the state in the same shapes and frames, refuse
bad input with the same ConfigError, and apply a leg fault the same way."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from echinus.model.contact import ContactParams
from echinus.sim.plant import Plant
from echinus.sim.world import World
from echinus.util.validation import ConfigError

PLANTS = ("world", "mujoco", "sil")

# How late a leg follows a command [s], per plant (the speed it then holds is the command's):
# World: at once (its legs are rate-controlled, sim/world.py); MuJoCo: the velocity servo's time
# constant is one step (armature = kv dt, sim/mjcf.py), so within a few steps; SIL: the LEGS frame's
# 2.86 ms on the UART (docs/protocol.md, byte budget) plus one pass of the chip's 1 kHz main loop
# (measured: the pins follow 6 steps = 3.0 ms after the frame is sent).
LAG = {"world": 0.0, "mujoco": 5 * 5.0e-4, "sil": 2.86e-3 + 1.0e-3}
# How far a leg may sit past its stop [m]: World and SIL (World's legs) clip to the stroke; MuJoCo's joint
# limit is a soft constraint (solreflimit = 2 dt, sim/mjcf.py) that lets a leg pushed against it in by
# ~0.2 um: 1 um bounds that.
STOP = {"world": 1e-12, "mujoco": 1e-6, "sil": 1e-12}


@pytest.fixture(params=PLANTS)
def plant(request: pytest.FixtureRequest) -> Iterator[Any]:
    kind = request.param
    if kind == "world":
        yield World()
    elif kind == "mujoco":
        pytest.importorskip("mujoco", reason="MuJoCo plant needs the mujoco extra (pip install 'echinus[mujoco]')")
        from echinus.sim.mujoco_world import MujocoWorld

        yield MujocoWorld()
    else:
        artifacts = request.getfixturevalue("firmware_build")  # skips without avr-gcc / libsimavr
        from echinus.hw.firmware import Firmware
        from echinus.hw.sil_plant import SilPlant

        fw = Firmware(*artifacts)
        try:
            yield SilPlant(firmware=fw)
        finally:
            fw.close()


def kind_of(plant: Any) -> str:
    return {"World": "world", "MujocoWorld": "mujoco", "SilPlant": "sil"}[type(plant).__name__]


def up_legs(plant: Any) -> tuple[int, int]:
    """The two legs pointing most nearly straight up at the identity attitude: they touch nothing."""
    order = np.argsort(plant.robot.leg_directions[:, 2])
    return int(order[-1]), int(order[-2])


def test_each_is_a_plant(plant: Any) -> None:
    assert isinstance(plant, Plant)
    # and the check can fail: a plant without step is not one
    class NoStep:
        robot, dt = plant.robot, plant.dt
        state = time = None

        def reset(self, *a: Any, **k: Any) -> None: ...
        def set_leg_fault(self, *a: Any) -> None: ...
        def set_external_wrench(self, *a: Any) -> None: ...
        def apply_impulse(self, *a: Any) -> None: ...

    assert not isinstance(NoStep(), Plant)


def test_rests_on_three_legs_at_the_same_height(plant: Any) -> None:
    plant.reset()
    assert plant.time == 0.0
    z0 = plant.state.position[2]
    assert z0 == pytest.approx(plant.robot.rest_height(), abs=1e-12)  # the default placement of every plant
    zero = np.zeros(plant.robot.n_legs)
    plant.step(zero, int(round(1.0 / plant.dt)))  # 1 s: settled (the contact's period is ~ms)
    s = plant.state
    touching = np.linalg.norm(s.contact_forces, axis=1) > 1e-6
    assert int(touching.sum()) == 3
    # Settled on the springs of three contacts: it sinks by the static overlap. The three feet stand
    # symmetrically about the centre on a level plane, so each carries m g / 3 and sinks m g / (3 k_n)
    # (k_n the normal stiffness; MuJoCo's soft contact is mapped to the same k_n, sim/mjcf.py, and
    # comes within 1e-4 of it: 1 % tolerance).
    m, g, k_n = plant.robot.mass, 9.81, ContactParams().k_n
    sink = z0 - s.position[2]
    assert sink == pytest.approx(m * g / (3 * k_n), rel=0.01), (sink, m * g / (3 * k_n))
    # the terrain carries the weight: sum of foot forces = m g, vertical (world frame)
    np.testing.assert_allclose(s.contact_forces.sum(axis=0), [0.0, 0.0, m * g], atol=0.01 * m * g)
    assert np.all(s.leg_loads[touching] > 0.0)  # compression along the legs that stand
    np.testing.assert_allclose(s.velocity, 0.0, atol=1e-3)


def test_a_leg_extends_by_speed_times_time(plant: Any) -> None:
    plant.reset()
    leg, n = up_legs(plant)[0], int(round(0.2 / plant.dt))
    t = n * plant.dt
    lo, s_max = plant.robot.leg_length_min, plant.robot.leg_speed
    for v_cmd, v_expect in ((0.5 * s_max, 0.5 * s_max), (-0.5 * s_max, 0.0), (3.0 * s_max, s_max)):
        plant.reset()
        u = np.zeros(plant.robot.n_legs)
        u[leg] = v_cmd
        plant.step(u, n)
        ext = plant.state.leg_lengths[leg] - lo
        # a retracted leg commanded to retract stays at its stop; a command beyond the full speed is clamped
        lag = LAG[kind_of(plant)]
        quant = s_max / 799 * t if kind_of(plant) == "sil" else 0.0  # PWM counts: 1/799 of full duty
        slack = STOP[kind_of(plant)]
        assert v_expect * (t - lag) - quant - slack <= ext <= v_expect * t + quant + slack, (v_cmd, ext, v_expect * t)
        assert ext <= plant.robot.leg_length_max - lo  # within the stroke
    others = np.delete(plant.state.leg_lengths, leg)
    np.testing.assert_allclose(others, lo, atol=STOP[kind_of(plant)])  # commanded 0: the others did not move


def test_state_shapes_and_frames(plant: Any) -> None:
    n = plant.robot.n_legs
    h = 0.5 * math.pi / 2  # a quarter turn about x: body z is world -y
    q = (math.cos(h), math.sin(h), 0.0, 0.0)
    vel, om = np.array([0.1, -0.2, 0.0]), np.array([0.0, 0.0, 0.5])
    plant.reset(position=(0.0, 0.0, 1.0), orientation=q, velocity=vel, angular_velocity=om)
    s = plant.state
    shapes = {"position": (3,), "orientation": (4,), "velocity": (3,), "angular_velocity": (3,),
              "leg_lengths": (n,), "leg_rates": (n,), "contact_forces": (n, 3), "leg_loads": (n,)}
    for key, shape in shapes.items():
        assert np.shape(getattr(s, key)) == shape, key
    assert s.time == 0.0
    np.testing.assert_allclose(s.orientation, q, atol=1e-15)
    np.testing.assert_allclose(s.velocity, vel, atol=1e-15)  # world frame
    np.testing.assert_allclose(s.angular_velocity, om, atol=1e-15)  # body frame
    steps = 200
    plant.step(np.zeros(n), steps)  # 0.1 s in the air: free fall, no contact
    s = plant.state
    t = steps * plant.dt
    assert s.time == pytest.approx(t, abs=1e-12) and plant.time == pytest.approx(t, abs=1e-12)
    np.testing.assert_allclose(s.contact_forces, 0.0, atol=0.0)
    # gravity acts along world -z whatever the attitude (velocity in the world frame) ...
    np.testing.assert_allclose(s.velocity, vel + [0.0, 0.0, -9.81 * t], atol=1e-9)
    # ... and a spin about the body's symmetry axis z stays (0, 0, 0.5) in the body frame, while the
    # attitude turns about world -y by 0.5 t
    np.testing.assert_allclose(s.angular_velocity, om, atol=1e-6)
    a = 0.5 * t
    q_turn = np.array([math.cos(a / 2), 0.0, -math.sin(a / 2), 0.0])
    w1, x1, y1, z1 = q_turn
    w2, x2, y2, z2 = q
    expect = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                       w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    np.testing.assert_allclose(s.orientation, expect, atol=1e-6)


BAD = [
    ("reset", {"position": (0.0, 0.0)}, "position has shape (2,); expected length 3"),
    ("reset", {"orientation": (2.0, 0.0, 0.0, 0.0)},
     "orientation = (2.0, 0.0, 0.0, 0.0) has norm 2; a unit quaternion (w, x, y, z) within 1e-06 is required"),
    ("reset", {"velocity": (0.0, math.nan, 0.0)}, "velocity[1] = nan must be finite"),
    ("reset", {"leg_lengths": [1.0] * 12}, "leg_lengths[0] = 1 is outside the allowed range"),
    ("step", {"leg_speeds": np.zeros(11)}, "leg_speeds has shape (11,); expected length 12"),
    ("step", {"leg_speeds": [math.inf] + [0.0] * 11}, "leg_speeds[0] = inf must be finite"),
    ("step", {"leg_speeds": np.zeros(12), "n": -1}, "n = -1 is outside the allowed range [0, 268435456] steps"),
    ("step", {"leg_speeds": np.zeros(12), "n": 1.5}, "n = 1.5 is not an integer"),
    ("set_leg_fault", {"leg": 12, "factor": 1.0, "force_limit": 10.0}, "leg = 12 is outside the allowed range [0, 11]"),
    ("set_leg_fault", {"leg": 0, "factor": 1.5, "force_limit": 10.0}, "factor = 1.5 is outside the allowed range"),
    ("set_leg_fault", {"leg": 0, "factor": 1.0, "force_limit": 0.0}, "force_limit = 0"),
]


@pytest.mark.parametrize(("method", "kwargs", "message"), BAD, ids=[f"{m}-{next(iter(k))}-{i}" for i, (m, k, _)
                                                                    in enumerate(BAD)])
def test_refuses_bad_input_alike(plant: Any, method: str, kwargs: dict[str, Any], message: str) -> None:
    with pytest.raises(ConfigError) as e:
        getattr(plant, method)(**kwargs)
    assert message in str(e.value)


def test_a_leg_fault_applies_alike(plant: Any) -> None:
    (leg, other), n = up_legs(plant), int(round(0.2 / plant.dt))
    t, v_cmd, lo = n * plant.dt, 0.5 * plant.robot.leg_speed, plant.robot.leg_length_min
    plant.set_leg_fault(leg, 0.0, plant.robot.force_limit)  # stuck
    plant.set_leg_fault(other, 0.5, plant.robot.force_limit)  # half speed
    plant.reset()  # faults are kept across reset
    u = np.zeros(plant.robot.n_legs)
    u[leg] = u[other] = v_cmd
    plant.step(u, n)
    s = plant.state
    assert s.leg_lengths[leg] - lo == pytest.approx(0.0, abs=1e-9)
    lag = LAG[kind_of(plant)]
    quant = plant.robot.leg_speed / 799 * t if kind_of(plant) == "sil" else 0.0
    ext = s.leg_lengths[other] - lo
    assert 0.5 * v_cmd * (t - lag) - quant - 1e-12 <= ext <= 0.5 * v_cmd * t + quant + 1e-12, (ext, 0.5 * v_cmd * t)
    plant.set_leg_fault(leg, 1.0, plant.robot.force_limit)  # healed: it moves again
    plant.step(u, n)
    assert plant.state.leg_lengths[leg] - lo >= v_cmd * (t - lag) - quant - 1e-12


def test_the_loops_drive_every_plant_alike(plant: Any, request: pytest.FixtureRequest) -> None:
    """The closed loop (control.loop) on the protocol alone: the compiled loop (a World in C++, the others
    behind its Plant trampoline) and the Python reference give bit-equal records on each plant."""
    from echinus.control.controller import ClosedLoopController
    from echinus.control.loop import run_closed_loop
    from echinus.control.routes import Route
    from echinus.control.sensors import SensorConfig
    from echinus.model.robot import RobotSpec

    runs = []
    for fast in (True, False):
        if fast is False and kind_of(plant) == "sil":  # a fresh chip, as the first run had
            from echinus.hw.firmware import Firmware
            from echinus.hw.sil_plant import SilPlant

            fw = Firmware(*request.getfixturevalue("firmware_build"))
            request.addfinalizer(fw.close)
            plant = SilPlant(firmware=fw)
        ctl = ClosedLoopController(RobotSpec.paper12(), Route.preset("line"))
        runs.append(run_closed_loop(plant, ctl, SensorConfig(), 2.0, seed=1, fast=fast))
    a, b = runs
    assert a.outcome == b.outcome == "timeout" and len(a.time) == 200
    for key in ("time", "position", "orientation", "leg_lengths", "commands", "heading", "imu"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert a.position[-1, 0] - a.position[0, 0] > 0.02  # it rolled along the line (+x)
