"""Broad phase (neighbour list over a static terrain grid) and overlapping boards as one surface."""

from __future__ import annotations

import numpy as np

import echinus as ec


def _drive(world: ec.World, seed: int) -> dict[str, np.ndarray]:
    spec = world.robot
    rng = np.random.default_rng(seed)
    u = rng.choice([-1.0, 1.0], size=(100, spec.n_legs)) * spec.leg_speed
    world.reset(position=(-2.0, -0.5, 0.4), velocity=(0.8, 0.2, 0.0))
    world.set_external_wrench(force=(4.0, 1.0, 0.0))
    return world.rollout(u, substeps=40)  # 2 s


def test_broad_phase_is_bit_identical_on_many_boards() -> None:
    """The paper robot rolled across 400 piles (2,300+ boxes): every recorded quantity is bit-equal
    with and without the neighbour list, the boards were touched, and far boards are not tested."""
    spec = ec.RobotSpec.paper12()
    terrain = ec.Terrain.boards(seed=1, max_height=0.2, count=400, area=(-3, 3, -3, 3), keep_clear=(-2, -0.5, 0.5))
    assert len(terrain) > 2000
    on = ec.World(spec, terrain, broad_phase=True)
    off = ec.World(spec, terrain, broad_phase=False)
    a, b = _drive(on, 3), _drive(off, 3)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    flat = _drive(ec.World(spec, ec.Terrain.flat()), 3)
    assert np.abs(a["position"][-1] - flat["position"][-1]).max() > 0.01  # the boards changed the run
    assert on._w.candidates < (len(terrain) - 1) / 10
    assert off._w.candidates == len(terrain) - 1


def test_coplanar_overlapping_boards_feel_like_one() -> None:
    """Resting on two overlapping boards whose tops are coplanar, the feet sink by the weight share
    over k_n as on one board (not half of it, as a sum of two contacts would)."""
    spec = ec.RobotSpec.paper12()
    one = ec.Terrain.flat().with_box((0, 0, 0.01), (1, 1, 0.01))
    two = ec.Terrain.flat().with_box((-0.2, 0, 0.01), (1, 1, 0.01)).with_box((0.2, 0.1, 0.01), (1, 1, 0.01), yaw=0.4)
    z = []
    for t in (ec.Terrain.flat(), one, two):
        w = ec.World(spec, t)
        top = 0.0 if len(t) == 1 else 0.02
        p0 = w.default_position()
        w.reset(position=(p0[0], p0[1], p0[2] + top))
        w.step(np.zeros(spec.n_legs), 20000)  # 10 s: settled
        z.append(w.state.position[2] - top)
    # On one board the robot rests as on the floor (the same contact), on two as on one; the static
    # overlap is 0.30 mm, so 1 % of it separates one surface from a sum of two (half the overlap).
    assert abs(z[1] - z[0]) < 1e-9
    share = spec.mass * 9.81 / 3 / ec.ContactParams().k_n
    assert abs(z[2] - z[1]) < 0.01 * share
