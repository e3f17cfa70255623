"""The dead-leg detector, the tipping plan and the host-side controller (echinus.control.dead_leg)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from echinus.control.controller import ClosedLoopController
from echinus.control.dead_leg import ROLES, DeadLegDetector, DeadLegLaw, DeadLegParams, faces, landing, roles, tip_plan
from echinus.control.gait import Gait, GaitParams
from echinus.control.loop import run_closed_loop
from echinus.control.routes import Route
from echinus.control.sensors import SensorConfig
from echinus.eval.experiments.common import SPEC
from echinus.sim.plants import make_plant
from echinus.util.quat import quat_mul, quat_to_matrix
from echinus.util.validation import ConfigError

DIRS = np.asarray(SPEC.leg_directions)


def _rest_on(tri: tuple[int, int, int]) -> np.ndarray:
    """The unit quaternion that turns the triangle's mean leg direction straight down (the robot resting on it)."""
    n = DIRS[list(tri)].sum(axis=0)
    n /= np.linalg.norm(n)
    down = np.array([0.0, 0.0, -1.0])
    axis = np.cross(n, down)
    s, c = np.linalg.norm(axis), float(np.dot(n, down))
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    h = 0.5 * math.atan2(s, c)
    return np.concatenate([[math.cos(h)], math.sin(h) * axis / s])


def _feet(q: np.ndarray, legs: list[int], length: float) -> dict[int, np.ndarray]:
    r = quat_to_matrix(q)
    return {k: (r @ DIRS[k] * length)[:2] for k in legs}


def test_faces_are_the_icosahedrons_twenty_and_each_edge_closes_two() -> None:
    tri, closing = faces(DIRS)
    assert len(tri) == 20 and len(closing) == 30
    assert all(len(v) == 2 for v in closing.values())
    with pytest.raises(ConfigError, match="12 icosahedral"):
        faces(DIRS[:10])


@pytest.mark.parametrize("dead", range(12))
def test_the_plan_never_pushes_with_or_lands_on_the_dead_foot(dead: int) -> None:
    tri_all, _ = faces(DIRS)
    start = next(t for t in tri_all if dead not in t)
    q = _rest_on(start)
    feet = _feet(q, list(start), SPEC.leg_length_min)
    goal = np.array([2.0, 0.0])
    plan = tip_plan(DIRS, feet, dead, goal, 0.13)
    assert plan is not None and len(plan) > 5
    # walk the plan through the model: each tip's pusher is on the triangle, the landing leg closes its edge
    on, pts = set(start), {k: np.asarray(p) for k, p in feet.items()}
    for a, b, c in plan:
        assert {a, b, c} == on and c != dead
        e = landing(DIRS, (a, b, c))
        assert e != dead
        u = (pts[b] - pts[a]) / np.linalg.norm(pts[b] - pts[a])
        foot = pts[a] + u * float(np.dot(pts[c] - pts[a], u))
        pts[e] = 2.0 * foot - pts.pop(c)  # c's point mirrored across the edge
        on = {a, b, e}
    centre = np.mean([pts[k] for k in on], axis=0)
    assert np.linalg.norm(centre - goal) <= 0.13 + 1e-9
    # ``through``: the last tip's centroid path passes the goal, never later than the centroid rule
    thru = tip_plan(DIRS, feet, dead, goal, 0.13, through=True)
    assert thru is not None and len(thru) <= len(plan)


def test_no_plan_from_a_triangle_that_holds_the_dead_leg_and_none_needed_at_the_goal() -> None:
    tri = faces(DIRS)[0][0]
    feet = _feet(_rest_on(tri), list(tri), SPEC.leg_length_min)
    assert tip_plan(DIRS, feet, tri[1], np.array([1.0, 0.0]), 0.1) is None
    far = next(k for k in range(12) if float(DIRS[k] @ DIRS[tri[0]]) < -0.9)  # the opposite leg: no triangle
    odd = {tri[0]: feet[tri[0]], tri[1]: feet[tri[1]], far: feet[tri[2]]}
    assert tip_plan(DIRS, odd, -1, np.array([1.0, 0.0]), 0.1) is None
    other = next(k for k in range(12) if k not in tri)
    centre = np.mean(list(feet.values()), axis=0)
    assert tip_plan(DIRS, feet, other, centre, 0.01) == []


def _axis_quat(axis: np.ndarray, angle: float) -> np.ndarray:
    return np.concatenate([[math.cos(0.5 * angle)], math.sin(0.5 * angle) * axis / np.linalg.norm(axis)])


def _push_ticks(det: DeadLegDetector, q0: np.ndarray, leg: int, ticks: int, healthy: bool,
                dt: float = 0.01) -> tuple[int | None, np.ndarray]:
    """Leg ``leg`` commanded out for ``ticks`` ticks, the others in. Stuck: the body does not move. Healthy: it
    turns about the edge of the other two support feet so that the pushing foot stays on the ground (its
    height relative to them kept, solved by bisection on the angle at every tick). What the detector names."""
    u = np.full(12, -SPEC.leg_speed)
    u[leg] = SPEC.leg_speed
    q = q0.copy()
    low = det.lowest(q0)
    a, b = (k for k in low if k != leg)

    def rel(qq: np.ndarray, ext: np.ndarray) -> float:
        z = (quat_to_matrix(qq) @ DIRS.T)[2] * (SPEC.leg_length_min + ext)
        return float(z[leg] - 0.5 * (z[a] + z[b]))

    named = None
    for _ in range(ticks):
        if healthy:  # the attitude at this tick answers the commands of the last (the estimate after them)
            ext = np.clip(det.ext + u * dt, 0.0, SPEC.leg_length_max - SPEC.leg_length_min)
            h0 = rel(q, det.ext)
            r = quat_to_matrix(q)
            axis = r @ (DIRS[b] - DIRS[a])
            lo_, hi_ = -0.2, 0.2
            for _ in range(60):
                mid = 0.5 * (lo_ + hi_)
                if (rel(quat_mul(_axis_quat(axis, mid), q), ext) - h0) * (rel(quat_mul(_axis_quat(axis, hi_), q), ext)
                                                                          - h0) > 0:
                    hi_ = mid
                else:
                    lo_ = mid
            q = quat_mul(_axis_quat(axis, 0.5 * (lo_ + hi_)), q)
        named = det.observe(q, u, dt)
    return named, q


def test_the_detector_names_a_support_leg_whose_push_does_not_tip_the_body() -> None:
    tri = faces(DIRS)[0][5]
    q0 = _rest_on(tri)
    p = DeadLegParams(enabled=True)
    ticks = int(math.ceil(1.2 * p.push_extension / (SPEC.leg_speed * 0.01)))
    for leg in tri:
        det = DeadLegDetector(SPEC, p)
        det.observe(q0, np.zeros(12), 0.01)
        assert set(det.lowest(q0)) == set(tri)
        assert _push_ticks(det, q0, leg, ticks, healthy=False)[0] == leg  # nothing turned: stuck
        assert det.ext[leg] < 0.5 * p.push_extension  # its estimate does not keep the push it did not make
        good = DeadLegDetector(SPEC, p)
        good.observe(q0, np.zeros(12), 0.01)
        named, q = _push_ticks(good, q0, leg, ticks, healthy=True)
        assert named is None and math.degrees(2 * math.acos(min(1.0, abs(float(q @ q0))))) > 10.0  # it tipped
    # a leg in the air (not among the three lowest feet) pushes nothing: never blamed
    air = next(k for k in range(12) if k not in tri)
    det = DeadLegDetector(SPEC, p)
    det.observe(q0, np.zeros(12), 0.01)
    u = np.full(12, -SPEC.leg_speed)
    u[air] = SPEC.leg_speed
    assert all(det.observe(q0, u, 0.01) is None for _ in range(4 * ticks))
    # two failed pushes needed: one is not enough
    det = DeadLegDetector(SPEC, dataclasses.replace(p, pushes=2))
    det.observe(q0, np.zeros(12), 0.01)
    assert _push_ticks(det, q0, tri[0], ticks, healthy=False)[0] is None
    for _ in range(2 * ticks):  # the push ends, the leg is drawn in
        det.observe(q0, np.full(12, -SPEC.leg_speed), 0.01)
    assert _push_ticks(det, q0, tri[0], ticks, healthy=False)[0] == tri[0]


def test_the_controller_is_the_inner_law_bit_for_bit_until_it_names_a_leg() -> None:
    rng = np.random.default_rng(7)
    law, wrapped = Gait(SPEC, GaitParams()), DeadLegLaw(Gait(SPEC, GaitParams()), SPEC, DeadLegParams(enabled=True),
                                                        (2.0, 0.0))
    q = _rest_on(faces(DIRS)[0][0])
    for k in range(400):
        q = quat_mul(np.concatenate([[1.0], 0.02 * rng.standard_normal(3)]), q)
        q /= np.linalg.norm(q)
        np.testing.assert_array_equal(wrapped(q, 0.1 * k, 0.01), law(q, 0.1 * k, 0.01))
    assert wrapped.detector.dead is None


def test_on_the_python_loop_healthy_runs_are_unchanged_and_the_compiled_loop_refuses_it() -> None:
    path, sensors = Route.line(1.0), SensorConfig()
    on = ClosedLoopController(SPEC, path, dead_leg=DeadLegParams(enabled=True))
    a = run_closed_loop(make_plant("prototype", SPEC, seed=4), on, sensors, 25.0, 4, fast=False)
    b = run_closed_loop(make_plant("prototype", SPEC, seed=4), ClosedLoopController(SPEC, path), sensors, 25.0, 4)
    for key in ("time", "position", "commands", "imu"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert on.law.detector.dead is None and a.outcome == b.outcome
    # the detector replayed on the compiled run's records agrees: it never fires
    assert DeadLegDetector(SPEC, DeadLegParams(enabled=True)).replay(b.imu, b.commands, b.tick_period) is None
    with pytest.raises(ConfigError, match="host only"):
        run_closed_loop(make_plant("prototype", SPEC, seed=4), on, sensors, 5.0, 4)


def test_around_the_packaged_policy_healthy_runs_are_unchanged() -> None:
    # the start-row policy reads both route headings (PolicyLaw.route(psi, psi_h)); the wrapper passes them on
    from importlib import resources

    from echinus.control.law_files import load_policy

    with resources.as_file(resources.files("echinus") / "data" / "policy.toml") as f:
        pol = load_policy(str(f))
    path, sensors = Route.line(1.0), SensorConfig()
    on = ClosedLoopController(SPEC, path, policy=pol, dead_leg=DeadLegParams(enabled=True))
    a = run_closed_loop(make_plant("prototype", SPEC, seed=5), on, sensors, 20.0, 5, fast=False)
    b = run_closed_loop(make_plant("prototype", SPEC, seed=5), ClosedLoopController(SPEC, path, policy=pol), sensors,
                        20.0, 5)
    for key in ("time", "position", "commands"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
    assert on.law.detector.dead is None and a.outcome == b.outcome


def _stuck_run(params: DeadLegParams, seed: int, timeout: float) -> tuple[Any, Any]:
    """The dead-leg family's trial of validation seed ``seed`` (leg seed mod 12 stuck from t = 0; the prototype
    robot and sensors the seed draws), the law with the controller, on the Python loop."""
    from echinus.tuning import policy_trials as P

    sp, _ = P.trial_spec(None, "dead_leg", seed, P.Difficulty(families=("dead_leg",), dead_at=(0.0, 0.0)),
                         "prototype", timeout, 30.0, gait=GaitParams())
    ctl = dataclasses.replace(sp.controller, dead_leg=params)
    run = run_closed_loop(sp.plant, ctl, sp.sensors, timeout, sp.seed, fast=False, initial=sp.initial,
                          events=sp.events, faults=sp.faults)
    return ctl.law, run


def test_a_leg_stuck_from_the_start_is_named_while_the_robot_stands_on_it() -> None:
    # Leg 4 (seed 20008), not under the start triangle: the law rolls onto it, a push of it fails, and the
    # detector names it there, on a triangle that holds it (a trap in the model: no plan; the law drives on).
    law, run = _stuck_run(DeadLegParams(enabled=True), 20008, 40.0)
    assert law.detector.dead == 4
    named = DeadLegDetector(SPEC, DeadLegParams(enabled=True)).replay(run.imu, run.commands, run.tick_period)
    assert named is not None and named[0] == 4  # the replay on the run's records: the same leg, the same tick
    assert named[1] * run.tick_period == pytest.approx(law.detector.dead_at, abs=1e-9)
    first = next(e for e in law.log if e[1] != "named")
    assert first[1] == "no plan" and 4 in first[2]


def test_a_leg_known_dead_from_the_start_is_never_put_down_and_the_plan_reaches_the_end() -> None:
    law, run = _stuck_run(DeadLegParams(enabled=True, known=4), 20008, 150.0)
    assert run.outcome == "reached" and any(e[1] == "plan" for e in law.log)
    from echinus.util.quat import quat_to_matrix as m

    z = np.array([(m(q) @ DIRS.T)[2] * ll for q, ll in zip(run.orientation, run.leg_lengths, strict=True)])
    assert np.all(np.argsort(z, axis=1)[:, :3] != 4)  # the dead foot is never one of the three lowest
    assert np.all(run.leg_lengths[:, 4] == run.leg_lengths[0, 4])


def test_params_are_checked() -> None:
    with pytest.raises(ConfigError, match="dead_leg.pushes"):
        DeadLegParams(pushes=0)
    with pytest.raises(ConfigError, match="dead_leg.reach"):
        DeadLegParams(reach=-1.0)
    with pytest.raises(ConfigError, match="dead_leg.known"):
        DeadLegLaw(Gait(SPEC, GaitParams()), SPEC, DeadLegParams(known=12), (1.0, 0.0))


@pytest.mark.parametrize("tri", faces(DIRS)[0][:5])
def test_the_move_roles_partition_the_legs_around_a_trap_triangle(tri: tuple[int, int, int]) -> None:
    tri_all, closing = faces(DIRS)
    dead = tri[0]
    r = roles(DIRS, tri, dead)
    legs = [k for role in ROLES for k in r[role]]
    assert sorted(legs + [dead]) == list(range(12))  # every leg once, the dead one in none
    assert [len(r[x]) for x in ROLES] == [2, 1, 2, 1, 5]
    a, b = r["side"]
    assert r["far"][0] in closing[(min(a, b), max(a, b))]  # across the edge the plan cannot push over
    c = DIRS @ DIRS[dead]
    near = set(np.flatnonzero((c > 0.3) & (c < 0.99)))
    assert near == {a, b, *r["wing"], *r["back"]}  # the dead leg's five neighbours
    assert all(float(DIRS[k] @ DIRS[dead]) < 0.3 for k in r["rest"] + r["far"])
    # a <-> b symmetric: the same roles whichever order the triangle comes in
    r2 = roles(DIRS, tri[::-1], dead)
    assert {x: sorted(y) for x, y in r2.items()} == {x: sorted(y) for x, y in r.items()}
    with pytest.raises(ConfigError, match="roles"):
        roles(DIRS, tri, next(k for k in range(12) if k not in tri))


def test_run_file_dead_leg_table(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """A run file's [dead_leg] table reaches the controller (on the Python loop only), round-trips through the
    summary, is absent from it when off, and a bad key, a bad level or the compiled loop is refused naming the
    file and key; `echinus robot` refuses the table."""
    from echinus.eval.robot_config import RobotRunConfig
    from echinus.eval.runs import RunConfig

    p = tmp_path / "run.toml"
    p.write_text("[run]\npath = 'line'\nfast = false\n[dead_leg]\nenabled = true\npushes = 2\nsink_ratio = 0.7\n")
    cfg = RunConfig.from_toml(p)
    ctl = cfg.make_controller()
    assert isinstance(ctl.law, DeadLegLaw) and ctl.dead_leg == DeadLegParams(enabled=True, pushes=2, sink_ratio=0.7)
    assert DeadLegParams.from_dict(cfg.to_dict()["dead_leg"]) == cfg.dead_leg
    assert "dead_leg" not in RunConfig().to_dict() and RunConfig().make_controller().dead_leg is None
    for text, key in (("fast = false\n[dead_leg]\nenabled = true\npushs = 2\n", "dead_leg.*pushs"),
                      ("fast = false\n[dead_leg]\nenabled = true\nsink_ratio = 2.0\n", "dead_leg.sink_ratio"),
                      ("fast = false\n[dead_leg]\nenabled = 'yes'\n", "dead_leg.enabled"),
                      ("fast = true\n[dead_leg]\nenabled = true\n", "dead_leg.enabled.*Python closed loop")):
        p.write_text("[run]\n" + text)
        with pytest.raises(ConfigError, match=rf"{p}.*{key}"):
            RunConfig.from_toml(p)
    p.write_text("[dead_leg]\nenabled = true\n")
    with pytest.raises(ConfigError, match=rf"{p}.*dead_leg"):
        RobotRunConfig.from_toml(p)
